//! Fitting the field calibration table and judging it out of sample.
//!
//! `fsm calibrate` fits every field-fitted quantity on the fit years alone: P(death | MAIS,
//! band) from the field, then the unsimulated regions' term from a run of the physics alone on
//! those years (case weights of the fit years, MAIS from the simulated regions only), and last
//! its minor-injury part by crash mode from a run with everything else in place. `fsm
//! loyo` repeats the whole fit leaving out one accident year at a time and applies each fit,
//! unchanged, to the year it never saw: `loyo.parquet`. The physics (vehicle sweep, occupant
//! functions, injury) does not depend on the accident years, so it is computed once.

use indicatif::ProgressBar;
use polars::prelude::*;
use std::path::{Path, PathBuf};

use super::{Pipeline, PipelineError};
use crate::field_fit::{self, FieldCalibration, FieldFitError};
use crate::harm::HarmTables;
use crate::layout;
use crate::table::read_parquet;
use crate::years::Years;

/// Columns of `loyo.parquet`, in order.
pub(crate) const LOYO_COLUMNS: [&str; 12] = [
    "held_out",
    "table",
    "band",
    "belt",
    "outcome",
    "model_share",
    "field_share",
    "ci_lo",
    "ci_hi",
    "in_interval",
    "field_rows",
    "fit_years",
];

fn stage_err(stage: &str) -> impl Fn(String) -> PipelineError + '_ {
    move |message| PipelineError::Stage {
        stage: stage.into(),
        message,
    }
}

/// The year-independent side of a run: every case's harm vector and the pulse features.
pub struct Physics {
    pub harm_vectors: DataFrame,
    pub pulse_features: DataFrame,
}

impl Physics {
    /// Vehicle sweep, occupant functions (trained as the run's occupant stage trains them) and
    /// injury stage, in memory.
    pub fn compute(p: &Pipeline, bar: &ProgressBar) -> Result<Self, PipelineError> {
        let sweep = crate::vehicle::run_sweep(&p.vehicle, &p.grid, &p.base_dir, bar)?;
        let occ = crate::occupant::run(
            &p.occupant,
            &p.vehicle,
            &p.grid,
            &sweep.pulse_features,
            &p.base_dir,
            bar,
        )
        .map_err(|e| PipelineError::in_stage("calibrate", e))?;
        let settings = p.injury.resolved(&p.base_dir);
        let model = crate::injury::HarmModel::load(&settings)
            .map_err(|e| PipelineError::in_stage("calibrate", e))?;
        let harm_vectors = crate::injury::vectors::harm_vectors(&model, &occ.occupant_response)
            .map_err(|e| PipelineError::in_stage("calibrate", e))?;
        Ok(Physics {
            harm_vectors,
            pulse_features: sweep.pulse_features,
        })
    }

    /// The physics of a run already in `dir` (`harm_vectors`, `pulse_features`).
    pub(crate) fn read(dir: &Path) -> Result<Self, PipelineError> {
        Ok(Physics {
            harm_vectors: read_parquet(dir.join(layout::HARM_VECTORS))?,
            pulse_features: read_parquet(dir.join(layout::PULSE_FEATURES))?,
        })
    }
}

/// The rows of `occupants` (the ingest table) of `years`.
pub(crate) fn occupants_of(
    occupants: &DataFrame,
    years: &Years,
) -> Result<DataFrame, PipelineError> {
    let y = crate::table::Columns::new(occupants, Path::new(layout::OCCUPANTS)).i64("year")?;
    let keep: BooleanChunked = y
        .iter()
        .map(|v| Some(v.is_some_and(|v| years.as_slice().iter().any(|&w| i64::from(w) == v))))
        .collect();
    occupants
        .filter(&keep)
        .map_err(PipelineError::stage_fn("calibrate"))
}

/// The harm stage of `p` on the accident years `years` of `occupants` (one sample, no split),
/// with the physics `physics` and the calibration `calibration`.
pub fn harm_on(
    p: &Pipeline,
    occupants: &DataFrame,
    years: &Years,
    physics: &Physics,
    calibration: &FieldCalibration,
    simulated_regions_only: bool,
) -> Result<HarmTables, PipelineError> {
    let settings = super::stats_settings(p);
    let validation = crate::stats::ValidationSettings {
        fit_years: None,
        check_years: None,
        ..p.validation.clone()
    };
    let speeds = crate::stats::speed::Speeds {
        single: p.vehicle.barrier_speeds_kph.clone(),
        headon: p.vehicle.headon_speeds_kph.clone(),
    };
    let inputs = crate::stats::StatsInputs {
        occupants,
        pulse_features: Some(&physics.pulse_features),
        years,
        validation: &validation,
        impact_speeds: &speeds,
        unknown_delta_v_scale: super::unknown_delta_v_scale(p, calibration),
    };
    let t = crate::stats::run(&settings, &p.grid, &inputs, &ProgressBar::hidden())?;
    // The baseline environment: no rate changes, no fleet-mix sweep.
    let harm_settings = crate::harm::HarmSettings {
        weights: Default::default(),
        fleet_mix: crate::harm::FleetMixSettings {
            ltv_shares: Vec::new(),
            baseline_ltv_share: None,
        },
        simulated_regions_only,
        ..p.harm.clone()
    };
    crate::harm::run(
        &harm_settings,
        &crate::harm::HarmInputs {
            case_weights: &t.case_weights,
            harm_vectors: &physics.harm_vectors,
            field_mais: &t.field_mais,
            field_dose: &t.field_dose,
            case_bands: &t.case_bands,
            calibration,
        },
    )
    .map_err(PipelineError::stage_fn("harm"))
}

/// Fit every field-fitted quantity on `fit_years` of `occupants`; `raw_files` are recorded
/// with their hashes.
pub(crate) fn fit(
    p: &Pipeline,
    occupants: &DataFrame,
    physics: &Physics,
    fit_years: &Years,
    raw_files: &[PathBuf],
) -> Result<FieldCalibration, PipelineError> {
    let occ = occupants_of(occupants, fit_years)?;
    let dvest = match &p.stats.dvest_bands_file {
        Some(f) => crate::stats::fit::DvBands::load(&p.resolve(f))
            .map_err(|e| PipelineError::in_stage("calibrate", e))?,
        None => crate::stats::fit::DvBands::embedded(),
    };
    let mut cal = field_fit::fit(&occ, fit_years, raw_files, &p.validation, &dvest)
        .map_err(|e| PipelineError::in_stage("calibrate", e))?;
    fit_other_regions(p, &occ, fit_years, physics, &mut cal)?;
    if p.stats.unknown_delta_v == crate::stats::UnknownDeltaVUse::FieldScaled {
        // The scale depends on the term and the term's band × belt cells (a little) on the
        // scale: alternate, scale then term, until the scale stops moving. The term is fitted
        // last, so its cells hold exactly; the all-occupant share is then off by what the last
        // term refit moved it.
        let mut previous: Option<field_fit::UnknownDeltaV> = None;
        for _ in 0..UNKNOWN_SCALE_ROUNDS {
            let u = fit_unknown_delta_v(p, &occ, fit_years, physics, &cal, previous.as_ref())?;
            let moved = previous
                .as_ref()
                .map_or(f64::INFINITY, |x| (u.scale - x.scale).abs());
            previous = Some(u.clone());
            cal.unknown_delta_v = Some(u);
            fit_other_regions(p, &occ, fit_years, physics, &mut cal)?;
            if moved < UNKNOWN_SCALE_SETTLED {
                break;
            }
        }
    }
    fit_minor(p, &occ, fit_years, physics, &mut cal)?;
    Ok(cal)
}

/// The minor-injury part of the unsimulated regions' term, by crash mode, from a run on the fit
/// years with everything else fitted (it moves MAIS 0 to 1 only, so nothing fitted before it
/// depends on it).
fn fit_minor(
    p: &Pipeline,
    occ: &DataFrame,
    fit_years: &Years,
    physics: &Physics,
    cal: &mut FieldCalibration,
) -> Result<(), PipelineError> {
    if cal.other_regions.is_none() {
        return Ok(());
    }
    let h = harm_on(p, occ, fit_years, physics, cal, false)?;
    let mut modes = Vec::new();
    for m in <crate::domain::Mode as crate::domain::Label>::ALL {
        modes.push(
            mode_mais1plus(&h.validation, &m.to_string())
                .map_err(PipelineError::stage_fn("calibrate"))?,
        );
    }
    if let Some(t) = cal.other_regions.as_mut() {
        t.minor = field_fit::regions::fit_minor(&modes, t.min_rows);
        t.check()
            .map_err(|e| PipelineError::in_stage("calibrate", FieldFitError::from(e)))?;
    }
    Ok(())
}

/// One crash mode's MAIS 1+ shares (model, field) and field rows (every level) in a validation
/// table, sample `all`, every vehicle and partner.
fn mode_mais1plus(
    validation: &DataFrame,
    mode: &str,
) -> PolarsResult<field_fit::regions::ModeShares> {
    let group = mode_group(validation, mode).collect()?;
    let level = group.column("mais")?.i32()?;
    let rows = group.column("field_rows")?.cast(&DataType::Int64)?;
    let rows = rows.i64()?;
    let (model, field) = (
        group.column("model_at_least")?.f64()?,
        group.column("field_at_least")?.f64()?,
    );
    let at1 = (0..group.height())
        .find(|&i| level.get(i) == Some(1))
        .ok_or_else(|| polars_err!(ComputeError: "validation has no {mode} MAIS 1 row"))?;
    let field_rows: i64 = rows.iter().flatten().sum();
    Ok(field_fit::regions::ModeShares {
        mode: mode.to_string(),
        model: model
            .get(at1)
            .ok_or_else(|| polars_err!(ComputeError: "{mode} MAIS 1+: no model share"))?,
        field: field
            .get(at1)
            .ok_or_else(|| polars_err!(ComputeError: "{mode} MAIS 1+: no field share"))?,
        field_rows: field_rows.max(0) as usize,
    })
}

/// The unsimulated regions' term, from a run of the physics alone on the fit years with the
/// table's other quantities as they stand.
fn fit_other_regions(
    p: &Pipeline,
    occ: &DataFrame,
    fit_years: &Years,
    physics: &Physics,
    cal: &mut FieldCalibration,
) -> Result<(), PipelineError> {
    let physics_only = harm_on(p, occ, fit_years, physics, cal, true)?;
    let bands = p.validation.bands();
    let (cells, pooled, field_all) =
        crate::harm::dose::region_fit_cells(&physics_only.dose_response, "all", &bands)
            .map_err(|e| PipelineError::in_stage("calibrate", e))?;
    cal.other_regions = Some(
        field_fit::regions::fit(
            &bands,
            &cells,
            &pooled,
            field_all,
            field_fit::regions::DEFAULT_MIN_ROWS,
            field_fit::regions::DEFAULT_MIN_EVENTS,
        )
        .map_err(|e| PipelineError::in_stage("calibrate", FieldFitError::from(e)))?,
    );
    Ok(())
}

/// Tolerance of the fitted severity scale (Brent's method).
const UNKNOWN_SCALE_TOL: f64 = 1e-4;
/// The scale-then-term rounds stop when the scale moves less than this, or after this many.
/// On 2005–2009 each round moves it about a tenth of the one before (0.822, 0.8027, 0.8006,
/// 0.80043, 0.80041), so the last scale is within about a tenth of this of the fixed point and
/// the all-occupant share within ~1e-5 of the field's.
const UNKNOWN_SCALE_SETTLED: f64 = 3e-3;
const UNKNOWN_SCALE_ROUNDS: usize = 8;
/// Half-width of the bracket around the previous round's scale.
const UNKNOWN_SCALE_NEAR: f64 = 0.03;

/// The model's and the field's MAIS 3+ share of all occupants on the fit years with the
/// crashes without a delta-V on severity scale `scale`.
struct ScaleProblem<'a> {
    p: &'a Pipeline,
    occ: &'a DataFrame,
    fit_years: &'a Years,
    physics: &'a Physics,
    cal: &'a FieldCalibration,
    /// Evaluations by scale (Brent's method starts from the bracket's ends, known already).
    seen: std::cell::RefCell<Vec<(f64, (f64, f64))>>,
}

impl ScaleProblem<'_> {
    fn shares(&self, scale: f64) -> Result<(f64, f64), PipelineError> {
        if let Some((_, v)) = self.seen.borrow().iter().find(|(x, _)| *x == scale) {
            return Ok(*v);
        }
        let mut cal = self.cal.clone();
        let mut u = cal
            .unknown_delta_v
            .clone()
            .unwrap_or(field_fit::UnknownDeltaV {
                scale,
                field_share: 0.0,
                model_share: 0.0,
                model_share_unscaled: 0.0,
                unknown_share: 0.0,
                unknown_mais3plus: 0.0,
                known_mais3plus: 0.0,
                rows: 0,
            });
        u.scale = scale;
        cal.unknown_delta_v = Some(u);
        let h = harm_on(self.p, self.occ, self.fit_years, self.physics, &cal, false)?;
        let v =
            all_occupants_mais3plus(&h.validation).map_err(PipelineError::stage_fn("calibrate"))?;
        self.seen.borrow_mut().push((scale, v));
        Ok(v)
    }
}

/// The root-finding view of a [`ScaleProblem`]: model − field.
struct ScaleCost<'a, 'b>(&'b ScaleProblem<'a>);

impl argmin::core::CostFunction for ScaleCost<'_, '_> {
    type Param = f64;
    type Output = f64;
    fn cost(&self, scale: &f64) -> Result<f64, argmin::core::Error> {
        let (model, field) = self.0.shares(*scale).map_err(argmin::core::Error::new)?;
        Ok(model - field)
    }
}

/// The rows of a validation table for the occupants of crash mode `mode` (`all`: every mode),
/// every vehicle and partner, sample `all`.
fn mode_group(validation: &DataFrame, mode: &str) -> LazyFrame {
    let all = crate::harm::ALL;
    validation.clone().lazy().filter(
        col("sample")
            .eq(lit("all"))
            .and(col("mode").eq(lit(mode)))
            .and(col("vehicle").eq(lit(all)))
            .and(col("partner").eq(lit(all))),
    )
}

/// The rows of a validation table for all occupants (every mode, vehicle, partner), sample `all`.
fn all_occupants(validation: &DataFrame) -> LazyFrame {
    mode_group(validation, crate::harm::ALL)
}

/// (model, field) MAIS 3+ share of all occupants, sample `all`, from a validation table.
fn all_occupants_mais3plus(validation: &DataFrame) -> PolarsResult<(f64, f64)> {
    let row = all_occupants(validation)
        .filter(col("mais").eq(lit(3)))
        .select([col("model_at_least"), col("field_at_least")])
        .collect()?;
    let get = |c: &str| -> PolarsResult<f64> {
        row.column(c)?
            .f64()?
            .get(0)
            .ok_or_else(|| polars_err!(ComputeError: "validation has no all-occupant MAIS 3+ row"))
    };
    Ok((get("model_at_least")?, get("field_at_least")?))
}

/// The severity scale of the crashes without a field delta-V that makes the model's MAIS 3+
/// share of all occupants the field's on the fit years (Brent's method within
/// [`field_fit::UNKNOWN_DELTA_V_SCALE_RANGE`]; at the range's end when the share cannot be
/// reached inside it), with the field evidence it stands for.
fn fit_unknown_delta_v(
    p: &Pipeline,
    occ: &DataFrame,
    fit_years: &Years,
    physics: &Physics,
    cal: &FieldCalibration,
    previous: Option<&field_fit::UnknownDeltaV>,
) -> Result<field_fit::UnknownDeltaV, PipelineError> {
    let problem = ScaleProblem {
        p,
        occ,
        fit_years,
        physics,
        cal,
        seen: Default::default(),
    };
    let [lo, hi] = field_fit::UNKNOWN_DELTA_V_SCALE_RANGE;
    // The model at scale 1 with the term fitted at scale 1: the first round's, carried on.
    let (unscaled, field) = match previous {
        Some(u) => (u.model_share_unscaled, u.field_share),
        None => problem.shares(1.0)?,
    };
    let near = previous.map(|u| u.scale);
    // The model above the field: the crashes without a delta-V are milder (scale below 1).
    let below = unscaled > field;
    let (mut a, mut b) = if below { (lo, 1.0) } else { (1.0, hi) };
    // A later round starts from a bracket around the last round's scale, when it holds the root.
    let mut bracketed = false;
    if let Some(x) = near {
        let (na, nb) = (
            (x - UNKNOWN_SCALE_NEAR).max(lo),
            (x + UNKNOWN_SCALE_NEAR).min(hi),
        );
        let (fa, fb) = (problem.shares(na)?, problem.shares(nb)?);
        if (fa.0 - fa.1) * (fb.0 - fb.1) < 0.0 {
            (a, b, bracketed) = (na, nb, true);
        }
    }
    // Without a root inside the range the scale stays at the range's end.
    let at_end = |end: f64| -> Result<bool, PipelineError> {
        let (m, _) = problem.shares(end)?;
        Ok((m - field).signum() == (unscaled - field).signum())
    };
    let end = if below { lo } else { hi };
    let scale = if unscaled == field {
        1.0
    } else if !bracketed && at_end(end)? {
        end
    } else {
        let solver = argmin::solver::brent::BrentRoot::new(a, b, UNKNOWN_SCALE_TOL);
        let res = argmin::core::Executor::new(ScaleCost(&problem), solver)
            .configure(|s| s.max_iters(60))
            .run()
            .map_err(|e| PipelineError::Solver {
                stage: "calibrate".into(),
                what: "fitting the unknown-delta-V scale",
                source: e.into(),
            })?;
        argmin::core::State::get_best_param(&res.state)
            .copied()
            .unwrap_or(1.0)
    };
    let (model, _) = problem.shares(scale)?;
    let ev = field_fit::unknown_delta_v_evidence(occ)
        .map_err(|e| PipelineError::in_stage("calibrate", e))?;
    Ok(field_fit::UnknownDeltaV {
        scale,
        field_share: field,
        model_share: model,
        model_share_unscaled: unscaled,
        unknown_share: ev.0,
        unknown_mais3plus: ev.1,
        known_mais3plus: ev.2,
        rows: occ.height(),
    })
}

/// Leave-one-year-out: for each year of the run, everything field-fitted is refitted on the
/// other years and applied unchanged to that year; its MAIS distribution (`table` =
/// `validation`, all occupants) and dose-response cells (`dose`, band × belt, every air bag
/// and vehicle) against the held-out year's field, and the fold's other-regions term
/// (`term`: q by band × belt in `model_share`).
pub fn loyo(
    p: &Pipeline,
    out_dir: &Path,
    progress: &ProgressBar,
) -> Result<DataFrame, PipelineError> {
    let err = stage_err("loyo");
    let occupants = read_parquet(out_dir.join(layout::OCCUPANTS))?;
    let physics = Physics::read(out_dir)?;
    let years = p.years.as_slice().to_vec();
    if years.len() < 2 {
        return Err(err(format!(
            "leave-one-year-out needs at least two accident years; the run has {}",
            p.years
        )));
    }
    progress.set_length(years.len() as u64);
    let mut frames = Vec::new();
    for &held in &years {
        progress.set_message(format!("{held}"));
        let fit_years = Years::new(years.iter().copied().filter(|&y| y != held).collect())
            .map_err(|e| PipelineError::in_stage("loyo", e))?;
        let check = Years::new(vec![held]).map_err(|e| PipelineError::in_stage("loyo", e))?;
        let cal = fit(p, &occupants, &physics, &fit_years, &[])?;
        let h = harm_on(
            p,
            &occupants_of(&occupants, &check)?,
            &check,
            &physics,
            &cal,
            false,
        )?;
        frames.push(
            fold_rows(held, &fit_years, &h, &cal)
                .map_err(|e| PipelineError::in_stage("loyo", e))?,
        );
        progress.inc(1);
    }
    concat(frames, UnionArgs::default())
        .and_then(|lf| lf.collect())
        .map_err(|e| PipelineError::in_stage("loyo", e))
}

/// One fold's rows of `loyo.parquet`.
fn fold_rows(
    held: u16,
    fit_years: &Years,
    h: &HarmTables,
    cal: &FieldCalibration,
) -> PolarsResult<LazyFrame> {
    let all = crate::harm::ALL;
    let overall = all_occupants(&h.validation);
    let level = overall.clone().select([
        lit("validation").alias("table"),
        lit(all).alias("band"),
        lit(all).alias("belt"),
        (lit("mais") + col("mais").cast(DataType::String)).alias("outcome"),
        col("model_share"),
        col("field_share"),
        col("ci_lo"),
        col("ci_hi"),
        col("in_interval"),
        col("field_rows").cast(DataType::Int64),
    ]);
    let at_least = overall.filter(col("mais").gt(lit(0))).select([
        lit("validation").alias("table"),
        lit(all).alias("band"),
        lit(all).alias("belt"),
        (lit("mais") + col("mais").cast(DataType::String) + lit("plus")).alias("outcome"),
        col("model_at_least").alias("model_share"),
        col("field_at_least").alias("field_share"),
        col("at_least_ci_lo").alias("ci_lo"),
        col("at_least_ci_hi").alias("ci_hi"),
        col("at_least_in_interval").alias("in_interval"),
        col("field_rows").cast(DataType::Int64),
    ]);
    let dose = h
        .dose_response
        .clone()
        .lazy()
        .filter(
            col("sample")
                .eq(lit("all"))
                .and(col("airbag").eq(lit(all)))
                .and(col("vehicle").eq(lit(all))),
        )
        .select([
            lit("dose").alias("table"),
            col("band"),
            col("belt"),
            col("outcome"),
            col("model_share"),
            col("field_share"),
            col("ci_lo"),
            col("ci_hi"),
            col("in_interval"),
            col("field_rows").cast(DataType::Int64),
        ]);
    let mut frames = vec![level, at_least, dose];
    if let Some(t) = &cal.other_regions {
        let n = t.cell.len();
        frames.push(
            df! {
                "table" => vec!["term"; n],
                "band" => t.cell.iter().map(|c| c.band.clone()).collect::<Vec<_>>(),
                "belt" => t.cell.iter().map(|c| c.belt.clone()).collect::<Vec<_>>(),
                "outcome" => vec!["q"; n],
                "model_share" => t.cell.iter().map(|c| c.q).collect::<Vec<_>>(),
                "field_share" => t.cell.iter().map(|c| Some(c.field_share)).collect::<Vec<_>>(),
                "ci_lo" => vec![None::<f64>; n],
                "ci_hi" => vec![None::<f64>; n],
                "in_interval" => vec![None::<bool>; n],
                "field_rows" => t.cell.iter().map(|c| c.field_rows as i64).collect::<Vec<_>>(),
            }?
            .lazy(),
        );
    }
    let held = i32::from(held);
    let fy = fit_years.to_string();
    Ok(concat(frames, UnionArgs::default())?
        .with_columns([
            lit(held).alias("held_out"),
            lit(fy.as_str()).alias("fit_years"),
        ])
        .select(LOYO_COLUMNS.iter().map(|c| col(*c)).collect::<Vec<_>>()))
}

/// Columns of `curve_sets.parquet`, in order.
pub const CURVE_SETS_COLUMNS: [&str; 15] = [
    "cti_curves",
    "chest_age",
    "sample",
    "years",
    "fit_relation",
    "levels_inside",
    "levels",
    "cells_inside",
    "cells",
    "chi2_levels",
    "mais2_model",
    "mais2_field",
    "mais3plus_model",
    "mais3plus_field",
    "is_run_setting",
];

/// The chest risk-curve sets compared by [`curve_sets`]: every CTI set of the risk-curve table
/// with and without the age tolerance.
pub(crate) fn chest_variants(p: &Pipeline) -> Result<Vec<(String, bool)>, PipelineError> {
    let settings = p.injury.resolved(&p.base_dir);
    let names = crate::injury::HarmModel::cti_set_names(&settings)
        .map_err(PipelineError::stage_fn("curve_sets"))?;
    Ok(names
        .into_iter()
        .flat_map(|n| [(n.clone(), true), (n, false)])
        .collect())
}

/// Each chest curve set judged as the run would use it: harm vectors from the run's occupant
/// responses with that set, the field calibration refitted on the fit years with it, and the
/// result on the fit years (in sample) and the check years (out of sample): MAIS 0..6 levels
/// inside the field's interval, MAIS 3+ band × belt cells (100+ rows) inside, and χ² of the
/// seven levels against the field's standard errors.
pub(crate) fn curve_sets(
    p: &Pipeline,
    out_dir: &Path,
    progress: &ProgressBar,
) -> Result<DataFrame, PipelineError> {
    let err = stage_err("curve_sets");
    let (Some(fit_years), Some(check_years)) = (
        p.validation.fit_years.clone(),
        p.validation.check_years.clone(),
    ) else {
        return Err(err(
            "comparing curve sets needs [validation] fit_years and check_years".into(),
        ));
    };
    let occupants = read_parquet(out_dir.join(layout::OCCUPANTS))?;
    let response = read_parquet(out_dir.join(layout::OCCUPANT_RESPONSE))?;
    let pulse_features = read_parquet(out_dir.join(layout::PULSE_FEATURES))?;
    let variants = chest_variants(p)?;
    progress.set_length(variants.len() as u64);
    let mut rows: Vec<CurveSetRow> = Vec::new();
    for (set, age) in variants {
        progress.set_message(format!("{set}{}", if age { " + age" } else { "" }));
        let mut q = p.clone();
        q.injury.cti_curves = set.clone();
        q.injury.chest_age = age;
        let settings = q.injury.resolved(&q.base_dir);
        let model = crate::injury::HarmModel::load(&settings)
            .map_err(|e| PipelineError::in_stage("curve_sets", e))?;
        let physics = Physics {
            harm_vectors: crate::injury::vectors::harm_vectors(&model, &response)
                .map_err(|e| PipelineError::in_stage("curve_sets", e))?,
            pulse_features: pulse_features.clone(),
        };
        let cal = fit(&q, &occupants, &physics, &fit_years, &[])?;
        for (sample, years) in [("fit", &fit_years), ("check", &check_years)] {
            let h = harm_on(
                &q,
                &occupants_of(&occupants, years)?,
                years,
                &physics,
                &cal,
                false,
            )?;
            let mut r = judge(&h).map_err(|e| PipelineError::in_stage("curve_sets", e))?;
            r.cti_curves = set.clone();
            r.chest_age = age;
            r.sample = sample.into();
            r.years = years.to_string();
            r.relation = cal.relation(years).into();
            r.is_run = set == p.injury.cti_curves && age == p.injury.chest_age;
            rows.push(r);
        }
        progress.inc(1);
    }
    curve_set_table(&rows).map_err(|e| PipelineError::in_stage("curve_sets", e))
}

#[derive(Debug, Default)]
struct CurveSetRow {
    cti_curves: String,
    chest_age: bool,
    sample: String,
    years: String,
    relation: String,
    levels_inside: i32,
    levels: i32,
    cells_inside: i32,
    cells: i32,
    chi2: f64,
    mais2: (f64, f64),
    mais3plus: (f64, f64),
    is_run: bool,
}

/// The verdicts of one harm run on its own (single) sample.
fn judge(h: &HarmTables) -> PolarsResult<CurveSetRow> {
    let all = crate::harm::ALL;
    let v = h
        .validation
        .clone()
        .lazy()
        .filter(
            col("mode")
                .eq(lit(all))
                .and(col("vehicle").eq(lit(all)))
                .and(col("partner").eq(lit(all))),
        )
        .sort(["mais"], Default::default())
        .collect()?;
    let f = |c: &str| -> PolarsResult<Vec<f64>> {
        Ok(v.column(c)?
            .f64()?
            .iter()
            .map(|x| x.unwrap_or(f64::NAN))
            .collect())
    };
    let (model, field, se) = (f("model_share")?, f("field_share")?, f("field_se")?);
    let (model_ge, field_ge) = (f("model_at_least")?, f("field_at_least")?);
    let inside: Vec<bool> = v
        .column("in_interval")?
        .bool()?
        .iter()
        .map(|b| b == Some(true))
        .collect();
    let chi2 = (0..v.height())
        .filter(|&k| se[k] > 0.0)
        .map(|k| ((model[k] - field[k]) / se[k]).powi(2))
        .sum();
    let d = h
        .dose_response
        .clone()
        .lazy()
        .filter(
            col("airbag")
                .eq(lit(all))
                .and(col("vehicle").eq(lit(all)))
                .and(col("band").neq(lit(all)))
                .and(col("belt").neq(lit(all)))
                .and(col("outcome").eq(lit("mais3plus")))
                .and(col("field_rows").gt_eq(lit(crate::report::dose::MIN_ROWS as i64))),
        )
        .collect()?;
    let cells_inside = d
        .column("in_interval")?
        .bool()?
        .iter()
        .filter(|b| *b == Some(true))
        .count();
    Ok(CurveSetRow {
        levels_inside: inside.iter().filter(|b| **b).count() as i32,
        levels: v.height() as i32,
        cells_inside: cells_inside as i32,
        cells: d.height() as i32,
        chi2,
        mais2: (model[2], field[2]),
        mais3plus: (model_ge[3], field_ge[3]),
        ..Default::default()
    })
}

fn curve_set_table(rows: &[CurveSetRow]) -> PolarsResult<DataFrame> {
    df! {
        "cti_curves" => rows.iter().map(|r| r.cti_curves.clone()).collect::<Vec<_>>(),
        "chest_age" => rows.iter().map(|r| r.chest_age).collect::<Vec<_>>(),
        "sample" => rows.iter().map(|r| r.sample.clone()).collect::<Vec<_>>(),
        "years" => rows.iter().map(|r| r.years.clone()).collect::<Vec<_>>(),
        "fit_relation" => rows.iter().map(|r| r.relation.clone()).collect::<Vec<_>>(),
        "levels_inside" => rows.iter().map(|r| r.levels_inside).collect::<Vec<_>>(),
        "levels" => rows.iter().map(|r| r.levels).collect::<Vec<_>>(),
        "cells_inside" => rows.iter().map(|r| r.cells_inside).collect::<Vec<_>>(),
        "cells" => rows.iter().map(|r| r.cells).collect::<Vec<_>>(),
        "chi2_levels" => rows.iter().map(|r| r.chi2).collect::<Vec<_>>(),
        "mais2_model" => rows.iter().map(|r| r.mais2.0).collect::<Vec<_>>(),
        "mais2_field" => rows.iter().map(|r| r.mais2.1).collect::<Vec<_>>(),
        "mais3plus_model" => rows.iter().map(|r| r.mais3plus.0).collect::<Vec<_>>(),
        "mais3plus_field" => rows.iter().map(|r| r.mais3plus.1).collect::<Vec<_>>(),
        "is_run_setting" => rows.iter().map(|r| r.is_run).collect::<Vec<_>>(),
    }
}
