//! Flags shared by the subcommands that run a pipeline file, and their validation into a
//! [`Pipeline`](crate::pipeline::Pipeline) with the command-line overrides applied.

use anyhow::Context;
use std::path::PathBuf;

use crate::pipeline::settings::Overrides;
use crate::pipeline::{Pipeline, Run, Years};

#[derive(Debug, Clone, clap::Args)]
pub(crate) struct PipelineArgs {
    /// Pipeline file (TOML), e.g. pipelines/baseline.toml.
    pub(crate) pipeline: PathBuf,
    /// Folder of raw CDS tables (overrides `[input] raw`).
    #[arg(long, value_name = "DIR")]
    pub(crate) raw: Option<PathBuf>,
    /// Accident years, e.g. 2005-2011 or 2004,2006-2008 (overrides `years`).
    #[arg(long, value_name = "YEARS")]
    pub(crate) years: Option<Years>,
    /// Output folder (default derived/<pipeline name>/).
    #[arg(long, value_name = "DIR")]
    pub(crate) out: Option<PathBuf>,
    /// Fail at once if another run is writing the output folder (default: wait for it).
    #[arg(long)]
    pub(crate) no_wait: bool,
    /// Print nothing but errors (no stage lines, no closing summary).
    #[arg(long, short = 'q')]
    pub(crate) quiet: bool,
}

impl PipelineArgs {
    /// Run options of these flags: progress bars on a terminal, stage lines unless quiet.
    pub(crate) fn run_options(&self, force: bool) -> crate::pipeline::RunOptions {
        use std::io::IsTerminal;
        crate::pipeline::RunOptions {
            force,
            progress: !self.quiet && std::io::stderr().is_terminal(),
            no_wait: self.no_wait,
            stage_lines: !self.quiet,
        }
    }

    /// Load the pipeline file and apply the overrides. Paths given on the command line are
    /// relative to the working directory, not to the pipeline file.
    pub(crate) fn load(&self) -> anyhow::Result<Pipeline> {
        let mut p = Pipeline::load(&self.pipeline)?;
        let cwd = std::env::current_dir().context("cannot read the working directory")?;
        p.apply_overrides(&Overrides {
            raw: self.raw.as_ref().map(|r| cwd.join(r)),
            years: self.years.clone(),
        });
        if let Some(o) = &self.out {
            p.output = Some(cwd.join(o));
        }
        Ok(p)
    }

    /// For a command that adds a stage to a finished run (`converge`, `loyo`, `curves`): the
    /// pipeline, with `needed` files required in its output folder (else an error saying to run
    /// `fsm run` first), and the run opened on that folder.
    pub(crate) fn open_after_run(&self, needed: &[&str]) -> anyhow::Result<(Pipeline, Run)> {
        let p = self.load()?;
        let out = p.output_dir();
        for f in needed {
            if !out.join(f).is_file() {
                anyhow::bail!(
                    "{} has no {f}: run `fsm run {}` with the same --raw/--years/--out first",
                    out.display(),
                    self.pipeline.display()
                );
            }
        }
        let run = Run::open(&p, self.run_options(false))?;
        Ok((p, run))
    }
}
