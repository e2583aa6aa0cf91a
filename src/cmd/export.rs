//! `fsm export <pipeline.toml> --csv [--to DIR]`: a run's tables as CSV (with
//! `dictionary.csv`), into the run folder's `csv/` (as its `export` stage) or into `--to DIR`.

use anyhow::Context;

use super::pipeline_args::PipelineArgs;
use crate::layout;
use crate::pipeline::{export, Run};

#[derive(Debug, clap::Args)]
pub(crate) struct ExportArgs {
    #[command(flatten)]
    pub(crate) pipeline: PipelineArgs,
    /// Write CSV (the one export format): one file per Parquet table, and dictionary.csv.
    #[arg(long, required = true)]
    pub(crate) csv: bool,
    /// Write the CSV files into this folder instead of the run folder's csv/.
    #[arg(long, value_name = "DIR")]
    pub(crate) to: Option<std::path::PathBuf>,
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let p = args.pipeline.load()?;
    let dir = p.output_dir();
    if !dir.join(layout::MANIFEST).is_file() {
        anyhow::bail!(
            "{} holds no run: run the pipeline first (`fsm run {}`)",
            dir.display(),
            p.source.display()
        );
    }
    if let Some(to) = &args.to {
        let cwd = std::env::current_dir().context("cannot read the working directory")?;
        let to = cwd.join(to);
        if to.starts_with(&dir) {
            return Err(super::BadInput::Argument(format!(
                "--to {} is inside the run folder: leave out --to to export into {}/csv",
                to.display(),
                dir.display()
            ))
            .into());
        }
        let n = export::export_to(&dir, &to)?;
        if !args.pipeline.quiet {
            eprintln!("wrote {n} CSV files to {}", to.display());
        }
        return Ok(());
    }
    let mut opts = args.pipeline.run_options(false);
    opts.progress = false;
    let mut run = Run::open(&p, opts)?;
    let r = export::run_export(&mut run)?;
    run.finish()?;
    if !args.pipeline.quiet {
        eprintln!(
            "{} CSV files in {}",
            r.outputs.len(),
            dir.join(export::CSV_DIR).display()
        );
    }
    Ok(())
}
