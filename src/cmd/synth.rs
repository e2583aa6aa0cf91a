//! `fsm synth`: write the synthetic sample, or (`--measure DIR`) measure its target shares on
//! real tables and print them as TOML (the source of `pipelines/tables/synth-targets.toml`).

use anyhow::Context;
use std::path::PathBuf;

use crate::cds::{self, synth::SynthTargets, SynthSettings};
use crate::pipeline::Years;

#[derive(Debug, clap::Args)]
pub(crate) struct SynthArgs {
    /// Output folder.
    #[arg(long, default_value = "raw/sample", value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// Random seed (the same seed writes the same files).
    #[arg(long, default_value_t = SynthSettings::default().seed)]
    pub(crate) seed: u64,
    /// Accident years.
    #[arg(long, default_value = "2005-2011", value_name = "YEARS")]
    pub(crate) years: Years,
    /// Cases per accident year.
    #[arg(long, default_value_t = SynthSettings::default().cases_per_year)]
    pub(crate) cases: usize,
    /// Target shares (TOML); default: the embedded pipelines/tables/synth-targets.toml.
    #[arg(long, value_name = "FILE")]
    pub(crate) targets: Option<PathBuf>,
    /// Instead of writing a sample, measure the target shares on the real tables in DIR and
    /// print them as TOML.
    #[arg(long, value_name = "DIR")]
    pub(crate) measure: Option<PathBuf>,
}

pub fn run(args: SynthArgs) -> anyhow::Result<()> {
    if let Some(dir) = &args.measure {
        let t: SynthTargets = cds::synth::targets::measure(dir, args.years.as_slice())?;
        let text = toml::to_string(&t).context("cannot write the targets as TOML")?;
        outln!(
            "# Target shares of the synthetic sample: unweighted row shares of the real NASS CDS\n\
             # tables, keyed by the value as written in the CSV exports (NA = missing).\n\
             # Regenerate: fsm synth --measure <nass-cds dir> --years {}\n{text}",
            args.years
        )?;
        return Ok(());
    }
    let s = SynthSettings {
        cases_per_year: args.cases,
        seed: args.seed,
        targets: args.targets,
    };
    cds::synthesize_sample(&args.out, args.years.as_slice(), &s)?;
    eprintln!(
        "wrote the synthetic sample ({} cases a year, {}) to {}",
        s.cases_per_year,
        args.years,
        args.out.display()
    );
    Ok(())
}
