//! `fsm ingest <pipeline.toml>`: the ingest stage alone.

use std::io::IsTerminal;

use super::pipeline_args::PipelineArgs;
use crate::pipeline::{self, Run, RunOptions};

#[derive(Debug, clap::Args)]
pub struct IngestArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Rerun even if the inputs are unchanged.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: IngestArgs) -> anyhow::Result<()> {
    let p = args.pipeline.load()?;
    let opts = RunOptions {
        force: args.force,
        progress: std::io::stderr().is_terminal(),
        no_wait: args.pipeline.no_wait,
    };
    let mut run = Run::open(&p, opts)?;
    pipeline::prepare_raw(&p)?;
    pipeline::run_ingest(&mut run, &p)?;
    let reports = run.finish()?;
    super::print_summary(&p, &reports);
    Ok(())
}
