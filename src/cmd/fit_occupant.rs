//! `fsm fit-occupant`: either
//! - `--training tests.csv [--out approx_fits.parquet]`: fit the approximating functions on real
//!   test results instead of the surrogate, write the coefficient table and print the
//!   regression-quality summary (CSV columns in `occupant::training` and docs/settings.md,
//!   "`[occupant]` and `[injury]`"); or
//! - `--calibrate [--table FILE] [--iters N]`: calibrate the surrogate's knobs (inside their
//!   ranges in `occupant_calibration.toml`) to the NCAP dummy responses on the vehicle stage's
//!   car barrier pulses, rewrite their values in the parameter table atomically (comments kept) and print the
//!   surrogate-vs-target table;
//! - `--check [--table FILE]`: print that table for a parameter table without changing it.

use anyhow::Context;
use std::path::{Path, PathBuf};

use super::BadInput;
use crate::dummy::DummyTable;
use crate::occupant::calibrate::{self, Check};
use crate::occupant::stage::calibration_pulses;
use crate::occupant::{approx, training, SurrogateParams};
use crate::vehicle::VehicleSettings;

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("mode").required(true).args(["training", "calibrate", "check"])))]
pub(crate) struct FitOccupantArgs {
    /// CSV of test results: configuration, five pulse features, hic15, hic36, chest_g, chest_d_mm.
    #[arg(long)]
    pub(crate) training: Option<PathBuf>,
    /// Where to write the fitted coefficients (Parquet).
    #[arg(long, default_value = "approx_fits.parquet")]
    pub(crate) out: PathBuf,
    /// Calibrate the surrogate parameter table instead of fitting.
    #[arg(long)]
    pub(crate) calibrate: bool,
    /// Print the surrogate-vs-target table of `--table` and change nothing.
    #[arg(long)]
    pub(crate) check: bool,
    /// The parameter table calibration starts from and rewrites (or `--check` reads).
    #[arg(long, default_value = "pipelines/tables/occupant_surrogate.toml")]
    pub(crate) table: PathBuf,
    /// Calibration table (target bands and the knobs to move, with their ranges); the shipped
    /// `pipelines/tables/occupant_calibration.toml` by default.
    #[arg(long)]
    pub(crate) calibration: Option<PathBuf>,
    /// Nelder–Mead iterations of the calibration.
    #[arg(long, default_value_t = 1500)]
    pub(crate) iters: u64,
    /// Folder the default vehicle models are resolved against.
    #[arg(long, default_value = "pipelines")]
    pub(crate) pipelines: PathBuf,
}

pub fn run(args: FitOccupantArgs) -> anyhow::Result<()> {
    match &args.training {
        Some(csv) => fit(csv, &args.out),
        None => {
            let cal = calibration_table(args.calibration.as_deref())?;
            if args.check {
                check_table(&args.table, &cal, &args.pipelines)
            } else {
                calibrate_table(&args.table, &cal, args.iters, &args.pipelines)
            }
        }
    }
}

fn fit(csv: &Path, out: &Path) -> anyhow::Result<()> {
    let obs = training::read_training_csv(csv).map_err(BadInput::file)?;
    let fits = approx::fit_all(&obs).with_context(|| format!("fitting {}", csv.display()))?;
    let mut table = approx::fits_table(&fits)?;
    crate::table::write_parquet(out, &mut table)?;
    out!("{}", approx::quality_markdown(&table)?)?;
    eprintln!(
        "{} fits from {} rows written to {}",
        fits.len(),
        obs.len(),
        out.display()
    );
    Ok(())
}

/// The surrogate-vs-target table as Markdown.
pub(crate) fn checks_markdown(checks: &[Check]) -> String {
    let mut s = String::from(
        "| check | condition | surrogate | target | source | pass |\n|---|---|---|---|---|---|\n",
    );
    for c in checks {
        let target = if c.target_high.is_finite() {
            format!("{}–{}", c.target_low, c.target_high)
        } else {
            format!("> {}", c.target_low)
        };
        s.push_str(&format!(
            "| {} | {} | {:.3} | {} | {} | {} |\n",
            c.check,
            c.condition,
            c.surrogate,
            target,
            c.source,
            match (c.pass, &c.known_miss) {
                (true, _) => "yes".to_string(),
                (false, None) => "**no**".to_string(),
                (false, Some(why)) => format!("**no** (known miss: {why})"),
            }
        ));
    }
    s
}

/// The text of an input table; a file that cannot be read is a bad input.
fn read_input(path: &Path) -> Result<String, BadInput> {
    std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(BadInput::file)
}

/// The calibration table at `path`, or the shipped one.
fn calibration_table(path: Option<&Path>) -> anyhow::Result<calibrate::CalibrationTable> {
    match path {
        None => Ok(calibrate::CalibrationTable::embedded().clone()),
        Some(p) => {
            let t = calibrate::CalibrationTable::parse(&read_input(p)?, &p.display().to_string())
                .map_err(BadInput::file)?;
            calibrate::knobs(&t)
                .with_context(|| format!("knobs of {}", p.display()))
                .map_err(BadInput::file)?;
            Ok(t)
        }
    }
}

fn check_table(
    table: &Path,
    cal: &calibrate::CalibrationTable,
    pipelines: &Path,
) -> anyhow::Result<()> {
    let text = read_input(table)?;
    let params =
        SurrogateParams::parse(&text, &table.display().to_string()).map_err(BadInput::file)?;
    let pulses = calibration_pulses(&VehicleSettings::default(), pipelines)?;
    let checks = calibrate::checks_against(&params, &DummyTable::embedded(), &pulses, cal)?;
    out!("{}", checks_markdown(&checks))?;
    let failed = checks.iter().filter(|c| !c.pass).count();
    let known = checks
        .iter()
        .filter(|c| !c.pass && c.known_miss.is_some())
        .count();
    eprintln!(
        "{failed} of {} checks outside their target ({known} of them known misses the calibration table declares)",
        checks.len()
    );
    Ok(())
}

fn calibrate_table(
    table: &Path,
    cal: &calibrate::CalibrationTable,
    iters: u64,
    pipelines: &Path,
) -> anyhow::Result<()> {
    let text = read_input(table)?;
    let base =
        SurrogateParams::parse(&text, &table.display().to_string()).map_err(BadInput::file)?;
    let dummies = DummyTable::embedded();
    let pulses = calibration_pulses(&VehicleSettings::default(), pipelines)?;
    let (params, cost) = calibrate::calibrate(&base, &dummies, &pulses, cal, iters)?;
    let knobs = calibrate::knobs(cal)?;
    let values = calibrate::knob_values(&params, &knobs);
    let new_text = calibrate::rewrite_values(&text, &values)?;
    // the rewritten file must parse to the calibrated parameters before it replaces the old one
    let again = SurrogateParams::parse(&new_text, &table.display().to_string())?;
    let checks = calibrate::checks_against(&again, &dummies, &pulses, cal)?;
    crate::table::write_text(table, &new_text)?;
    for (k, v) in &values {
        eprintln!("{k} = {v:.4e}");
    }
    eprintln!("cost {cost:.5}; {} rewritten", table.display());
    out!("{}", checks_markdown(&checks))?;
    Ok(())
}
