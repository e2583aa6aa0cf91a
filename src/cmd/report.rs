//! `fsm report <pipeline.toml> [--out DIR]`: rebuild the validation report from a run's existing
//! outputs, without running any stage.

use super::pipeline_args::PipelineArgs;
use crate::pipeline::{self, Run};

#[derive(Debug, clap::Args)]
pub(crate) struct ReportArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
}

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let p = args.pipeline.load()?;
    let dir = p.output_dir();
    if !dir.is_dir() {
        anyhow::bail!(
            "output folder {} does not exist: run the pipeline first (`fsm run {}`)",
            dir.display(),
            p.source.display()
        );
    }
    // Like a run: under the folder's lock, the report lands with an updated manifest.
    let mut opts = args.pipeline.run_options(true);
    opts.progress = false;
    opts.stage_lines = false;
    let run = Run::open(&p, opts)?;
    let reports = pipeline::finish_with_report(run, &p)?;
    if args.pipeline.quiet {
        return Ok(());
    }
    for r in reports.iter().filter(|r| r.stage == "report") {
        for o in r
            .outputs
            .iter()
            .filter(|o| o.path.ends_with(".html") || o.path.ends_with(".md"))
        {
            eprintln!("wrote {}", dir.join(&o.path).display());
        }
        let figures = r
            .outputs
            .iter()
            .filter(|o| o.path.ends_with(".svg"))
            .count();
        eprintln!("{figures} figures beside report.md");
    }
    Ok(())
}
