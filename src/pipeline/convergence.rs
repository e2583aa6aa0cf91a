//! Speed-grid convergence: the harm totals of a run recomputed on finer and coarser speed
//! grids (every grid evenly spaced over the same range), so a reader can see that the chosen
//! number of speeds is enough. Each grid re-runs the vehicle sweep, predicts the occupant
//! responses with the run's own approximating functions (`approx_fits.parquet`: they depend on
//! the designed training pulses, not on the grid), the injury stage, the statistics stage on the
//! run's `occupants.parquet` and the harm totals; nothing of the run itself is changed.
//! `convergence.parquet` holds one row per grid and AIS level.

use indicatif::ProgressBar;
use polars::prelude::*;
use std::path::Path;

use super::{Pipeline, PipelineError};
use crate::layout;
use crate::table::read_parquet;

/// Columns of `convergence.parquet`, in order.
pub(crate) const CONVERGENCE_COLUMNS: [&str; 8] = [
    "grid",
    "n_speeds",
    "speeds_kph",
    "mais",
    "expected_occupants",
    "share",
    "at_least_share",
    "expected_deaths",
];

/// `n` speeds evenly spaced over [lo, hi].
pub(crate) fn even_speeds(n: usize, lo: f64, hi: f64) -> Vec<f64> {
    if n == 1 {
        return vec![lo];
    }
    (0..n)
        .map(|i| {
            let x = lo + (hi - lo) * i as f64 / (n - 1) as f64;
            (x * 100.0).round() / 100.0
        })
        .collect()
}

fn stage_err(e: impl Into<PipelineError>) -> PipelineError {
    PipelineError::in_stage("convergence", e)
}

/// The all-occupant harm table (long, by MAIS) of `p` with `n` speeds from `lo` to `hi` in both
/// modes, or with the pipeline's own speed lists when `n` is `None`.
fn totals(
    p: &Pipeline,
    n: Option<usize>,
    range: (f64, f64),
    occupants: &DataFrame,
    fits: &crate::occupant::ApproxFunctions,
    calibration: &crate::field_fit::FieldCalibration,
) -> Result<(DataFrame, Vec<f64>), PipelineError> {
    let mut q = p.clone();
    if let Some(n) = n {
        let speeds = even_speeds(n, range.0, range.1);
        q.grid.n_speeds = n;
        q.vehicle.barrier_speeds_kph = speeds.clone();
        q.vehicle.headon_speeds_kph = speeds;
    }
    let bar = ProgressBar::hidden();
    let sweep = crate::vehicle::run_sweep(&q.vehicle, &q.grid, &q.base_dir, &bar)?;
    let response =
        crate::occupant::predict_cases(fits, &q.grid, &sweep.pulse_features).map_err(stage_err)?;
    let model =
        crate::injury::HarmModel::load(&q.injury.resolved(&q.base_dir)).map_err(stage_err)?;
    let hv = crate::injury::vectors::harm_vectors(&model, &response).map_err(stage_err)?;
    let settings = super::stats_settings(&q);
    // One sample (the run's years): the totals, not the fit/check split, are compared.
    let validation = crate::stats::ValidationSettings {
        fit_years: None,
        check_years: None,
        ..q.validation.clone()
    };
    let speeds = crate::stats::speed::Speeds {
        single: q.vehicle.barrier_speeds_kph.clone(),
        headon: q.vehicle.headon_speeds_kph.clone(),
    };
    let inputs = crate::stats::StatsInputs {
        occupants,
        pulse_features: Some(&sweep.pulse_features),
        years: &q.years,
        validation: &validation,
        impact_speeds: &speeds,
        unknown_delta_v_scale: super::unknown_delta_v_scale(&q, calibration),
    };
    let t = crate::stats::run(&settings, &q.grid, &inputs, &bar)?;
    let harm_settings = crate::harm::HarmSettings {
        fleet_mix: crate::harm::FleetMixSettings {
            ltv_shares: Vec::new(),
            baseline_ltv_share: None,
        },
        ..q.harm.clone()
    };
    let h = crate::harm::run(
        &harm_settings,
        &crate::harm::HarmInputs {
            case_weights: &t.case_weights,
            harm_vectors: &hv,
            field_mais: &t.field_mais,
            field_dose: &t.field_dose,
            case_bands: &t.case_bands,
            calibration,
        },
    )
    .map_err(stage_err)?;
    let all = h
        .harm
        .lazy()
        .filter(
            col("mode")
                .eq(lit(crate::harm::ALL))
                .and(col("vehicle").eq(lit(crate::harm::ALL)))
                .and(col("partner").eq(lit(crate::harm::ALL))),
        )
        .sort(["mais"], Default::default())
        .collect()
        .map_err(stage_err)?;
    Ok((all, q.vehicle.barrier_speeds_kph.clone()))
}

/// The convergence table of a run already in `out_dir` (its occupants and approximating
/// functions): the run's own grid, then evenly spaced grids of each size in `sizes` over the
/// run's barrier speed range.
pub(crate) fn convergence(
    p: &Pipeline,
    out_dir: &Path,
    sizes: &[usize],
    progress: &ProgressBar,
) -> Result<DataFrame, PipelineError> {
    let occupants = read_parquet(out_dir.join(layout::OCCUPANTS))?;
    let fits_path = out_dir.join(layout::APPROX_FITS);
    let fits = crate::occupant::ApproxFunctions::from_table(&read_parquet(&fits_path)?, &fits_path)
        .map_err(stage_err)?;
    let (calibration, _) = super::field_calibration(p)?;
    let speeds = &p.vehicle.barrier_speeds_kph;
    let lo = speeds.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = speeds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut grids: Vec<(String, Option<usize>)> = vec![("pipeline".into(), None)];
    grids.extend(sizes.iter().map(|&n| (format!("even_{n}"), Some(n))));
    progress.set_length(grids.len() as u64);
    let mut frames = Vec::new();
    for (label, n) in grids {
        progress.set_message(label.clone());
        let (h, speeds) = totals(p, n, (lo, hi), &occupants, &fits, &calibration)?;
        let n_speeds = speeds.len() as i32;
        let speeds_text = speeds
            .iter()
            .map(|s| format!("{s}"))
            .collect::<Vec<_>>()
            .join(", ");
        let share: Vec<f64> = h
            .column("share")
            .and_then(|c| c.f64().cloned())
            .map_err(stage_err)?
            .iter()
            .flatten()
            .collect();
        let at_least: Vec<f64> = (0..share.len())
            .map(|k| share[k..].iter().sum::<f64>())
            .collect();
        frames.push(
            h.lazy()
                .with_columns([
                    lit(label.as_str()).alias("grid"),
                    lit(n_speeds).alias("n_speeds"),
                    lit(speeds_text.as_str()).alias("speeds_kph"),
                    lit(Series::new("at_least_share".into(), at_least)),
                ])
                .select(
                    CONVERGENCE_COLUMNS
                        .iter()
                        .map(|c| col(*c))
                        .collect::<Vec<_>>(),
                ),
        );
        progress.inc(1);
    }
    concat(frames, UnionArgs::default())
        .and_then(|lf| lf.collect())
        .map_err(stage_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn even_speeds_span_the_range() {
        assert_eq!(even_speeds(10, 8.0, 80.0)[..3], [8.0, 16.0, 24.0]);
        let s = even_speeds(14, 8.0, 80.0);
        assert_eq!((s.len(), s[0], s[13]), (14, 8.0, 80.0));
        assert!(s.windows(2).all(|w| w[1] > w[0]));
    }
}
