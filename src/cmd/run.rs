//! `fsm run <pipeline.toml>`: every stage, reusing those whose inputs did not change.

use std::io::IsTerminal;

use super::pipeline_args::PipelineArgs;
use crate::pipeline::{self, RunOptions};

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Rerun every stage, even those whose inputs and settings are unchanged.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let p = args.pipeline.load()?;
    let opts = RunOptions {
        force: args.force,
        progress: std::io::stderr().is_terminal(),
        no_wait: args.pipeline.no_wait,
    };
    let reports = pipeline::run_all(&p, opts)?;
    super::print_summary(&p, &reports);
    Ok(())
}
