//! `fsm calibrate <pipeline.toml> [--raw DIR] [--fit-years YEARS] [--out FILE]`: fit the
//! field-fitted quantities (P(death | MAIS, delta-V band) and the unsimulated regions' term) on
//! the fit years only and write the table every run applies unchanged (`[harm]
//! field_calibration`, by default `pipelines/tables/field_calibration.toml` beside the pipeline
//! file).

use anyhow::Context;
use indicatif::ProgressBar;
use std::path::PathBuf;

use std::io::IsTerminal;

use crate::pipeline::{calibration, Pipeline, Years};

#[derive(Debug, clap::Args)]
pub(crate) struct CalibrateArgs {
    /// Pipeline file (TOML): its subset rules, [validation] split and bands are used.
    pub(crate) pipeline: PathBuf,
    /// Folder of raw CDS tables (overrides `[input] raw`).
    #[arg(long, value_name = "DIR")]
    pub(crate) raw: Option<PathBuf>,
    /// The accident years to fit on (default: the pipeline's [validation] fit_years).
    #[arg(long, value_name = "YEARS")]
    pub(crate) fit_years: Option<Years>,
    /// Where to write the table (default: the pipeline's [harm] field_calibration, else
    /// tables/field_calibration.toml beside the pipeline file).
    #[arg(long, value_name = "FILE")]
    pub(crate) out: Option<PathBuf>,
}

pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    let mut p = Pipeline::load(&args.pipeline)?;
    let cwd = std::env::current_dir().context("cannot read the working directory")?;
    let fit_years = match (&args.fit_years, &p.validation.fit_years) {
        (Some(y), _) | (None, Some(y)) => y.clone(),
        (None, None) => anyhow::bail!(
            "{}: no fit years: set [validation] fit_years or pass --fit-years",
            args.pipeline.display()
        ),
    };
    p.apply_overrides(&crate::pipeline::settings::Overrides {
        raw: args.raw.as_ref().map(|r| cwd.join(r)),
        years: Some(fit_years.clone()),
    });
    crate::pipeline::prepare_raw(&p)?;
    let raw = p.raw_dir();
    let files = crate::cds::input_files(&raw, fit_years.as_slice())?;
    let t = crate::cds::ingest(
        &raw,
        fit_years.as_slice(),
        &p.subset,
        &ProgressBar::hidden(),
    )?;
    // The physics does not depend on the accident years: vehicle sweep, occupant functions and
    // injury as a run computes them.
    let bar = if std::io::stderr().is_terminal() {
        let b = ProgressBar::new_spinner();
        b.set_message("physics: vehicle sweep, occupant functions, injury");
        b.enable_steady_tick(std::time::Duration::from_millis(120));
        b
    } else {
        ProgressBar::hidden()
    };
    let physics = calibration::Physics::compute(&p, &bar)?;
    bar.finish_and_clear();
    let cal = calibration::fit(&p, &t.occupants, &physics, &fit_years, &files)?;
    let out = match (&args.out, &p.harm.field_calibration) {
        (Some(o), _) => cwd.join(o),
        (None, Some(f)) => p.resolve(f),
        (None, None) => p.base_dir.join("tables").join("field_calibration.toml"),
    };
    crate::table::write_text(&out, &cal.to_toml()?)?;
    print_death_table(&cal, &fit_years, t.occupants.height(), files.len())?;
    if let Some(r) = &cal.other_regions {
        print_other_regions(r)?;
    }
    if let Some(u) = &cal.unknown_delta_v {
        print_unknown_delta_v(u)?;
    }
    outln!("wrote {}", out.display())?;
    Ok(())
}

/// P(death | MAIS, band) as fitted: one row a MAIS level, one column a band.
fn print_death_table(
    cal: &crate::field_fit::FieldCalibration,
    fit_years: &Years,
    occupants: usize,
    files: usize,
) -> anyhow::Result<()> {
    outln!(
        "P(death | MAIS, delta-V band), fitted on {fit_years} ({} occupants, {} files):",
        occupants,
        files
    )?;
    let bands = cal.death.bands();
    let labels: Vec<String> = (0..bands.len()).map(|b| bands.label(b)).collect();
    outln!(
        "{:>6}  {}",
        "MAIS",
        labels
            .iter()
            .map(|l| format!("{l:>20}"))
            .collect::<String>()
    )?;
    for k in 0..=6u8 {
        let cells: String = labels
            .iter()
            .map(|l| {
                let c = cal
                    .death
                    .cell
                    .iter()
                    .find(|c| c.mais == k && &c.band == l)
                    .expect("every cell is fitted");
                format!(
                    "{:>20}",
                    format!(
                        "{:.4} ({}/{}){}",
                        c.p,
                        c.deaths,
                        c.rows,
                        if c.pooled { "*" } else { "" }
                    )
                )
            })
            .collect();
        outln!("{k:>6}  {cells}")?;
    }
    outln!(
        "(deaths/rows; * = pooled over bands, fewer than {} rows)",
        cal.death.min_rows
    )?;
    Ok(())
}

/// The unsimulated regions' term: q by band and belt, and the level shares by band.
fn print_other_regions(r: &crate::field_fit::regions::OtherRegions) -> anyhow::Result<()> {
    outln!(
        "\nUnsimulated regions: P(serious injury) by delta-V band and belt (field / physics MAIS 3+, rows):"
    )?;
    for c in &r.cell {
        outln!(
            "{:>8} {:>9}  q {:.4}  (field {:.4} / physics {:.4}, {} rows){}",
            c.band,
            c.belt,
            c.q,
            c.field_share,
            c.physics_share,
            c.field_rows,
            if c.pooled { " pooled over belts" } else { "" }
        )?;
    }
    outln!(
        "P(AIS >= 4, 5, 6 | AIS 3+) of those injuries, all bands: {:.3}, {:.3}, {:.3}",
        r.given_serious[0],
        r.given_serious[1],
        r.given_serious[2]
    )?;
    for sv in &r.severity {
        let level = |i: usize| {
            format!(
                "{:.3}{}",
                sv.given_serious[i],
                if sv.pooled[i] { "*" } else { "" }
            )
        };
        outln!(
            "{:>8}: {}, {}, {}  (field MAIS 4+/5+/6+ rows {}/{}/{})",
            sv.band,
            level(0),
            level(1),
            level(2),
            sv.field_events[0],
            sv.field_events[1],
            sv.field_events[2]
        )?;
    }
    outln!(
        "(* = the all-band value, fewer than {} field rows at that level)",
        r.min_events
    )?;
    if !r.minor.is_empty() {
        outln!("Minor (AIS 1) injury by crash mode (field / model MAIS 1+ before it, rows):")?;
        for m in &r.minor {
            outln!(
                "{:>8}  p {:.4}  (field {:.4} / model {:.4}, {} rows)",
                m.mode,
                m.p,
                m.field_share,
                m.model_share,
                m.field_rows
            )?;
        }
    }
    Ok(())
}

/// The severity scale of the crashes without a delta-V, with the evidence behind it.
fn print_unknown_delta_v(u: &crate::field_fit::UnknownDeltaV) -> anyhow::Result<()> {
    outln!(
        "\nCrashes without a delta-V ({:.1}% of the weight; field MAIS 3+ {:.2}% against {:.2}% with one):\n\
         severity scale {:.3}: model MAIS 3+ of all occupants {:.2}% (scale 1: {:.2}%), field {:.2}%",
        100.0 * u.unknown_share,
        100.0 * u.unknown_mais3plus,
        100.0 * u.known_mais3plus,
        u.scale,
        100.0 * u.model_share,
        100.0 * u.model_share_unscaled,
        100.0 * u.field_share
    )?;
    Ok(())
}
