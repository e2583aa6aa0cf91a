//! `fsm ingest <pipeline.toml>`: the ingest stage alone.

use super::pipeline_args::PipelineArgs;
use crate::pipeline::{self, Run};

#[derive(Debug, clap::Args)]
pub(crate) struct IngestArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
    /// Rerun even if the inputs are unchanged.
    #[arg(long)]
    pub(crate) force: bool,
}

pub fn run(args: IngestArgs) -> anyhow::Result<()> {
    let p = args.pipeline.load()?;
    let opts = args.pipeline.run_options(args.force);
    let mut run = Run::open(&p, opts)?;
    let done = pipeline::prepare_raw(&p)
        .and_then(|()| pipeline::run_ingest(&mut run, &p))
        .and_then(|_| run.finish());
    if done.is_err() {
        super::say_nothing_changed(&p, args.pipeline.quiet);
    }
    done?;
    if !args.pipeline.quiet {
        eprintln!("outputs in {}", p.output_dir().display());
    }
    Ok(())
}
