//! `fsm run <pipeline.toml>`: every stage, reusing those whose inputs did not change; a line per
//! stage as it ends, a closing summary with the verdicts; `--check` gates on them.

use std::time::Instant;

use super::pipeline_args::PipelineArgs;
use crate::pipeline;

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
    /// Rerun every stage, even those whose inputs and settings are unchanged.
    #[arg(long)]
    pub(crate) force: bool,
    /// Exit with status 3 when a required validation criterion fails (also `[verdict] check`).
    #[arg(long)]
    pub(crate) check: bool,
    /// Print `summary.json` (verdicts and headline figures) on stdout.
    #[arg(long)]
    pub(crate) json: bool,
    /// Survey-design replicates for the intervals (overrides `[uncertainty] replicates`; 0 turns
    /// the uncertainty stage off).
    #[arg(long, value_name = "N")]
    pub(crate) replicates: Option<usize>,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let mut p = args.pipeline.load()?;
    if let Some(n) = args.replicates {
        p.set_replicates(n)?;
    }
    let opts = args.pipeline.run_options(args.force);
    let reports = match pipeline::run_all(&p, opts) {
        Ok(r) => r,
        Err(e) => {
            super::say_nothing_changed(&p, args.pipeline.quiet);
            return Err(e.into());
        }
    };
    super::finish(
        &p,
        &reports,
        t0,
        &super::Finish {
            quiet: args.pipeline.quiet,
            json: args.json,
            check: args.check || p.verdict.check,
        },
    )
}
