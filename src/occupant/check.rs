//! The approximating functions held against the surrogate itself on the grid's own crash
//! pulses (`fsm approx-check`, `approx_check.parquet`). The regressions are fitted on designed
//! pulses (stiffness factors × speeds); the harm stage applies them to the sweep's pulses,
//! which are none of those. Running the surrogate on each grid pulse for every configuration
//! of its vehicle class and comparing with the prediction measures the error the
//! approximation adds where it is used — the out-of-design counterpart of the fits'
//! leave-one-out error, and the measure by which a smaller design is judged.

use indicatif::ProgressBar;
use polars::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

use super::approx::{ApproxFunctions, Observation, Target};
use super::stage::{crash_keys, features_by_key, grid_configs, surrogate_models};
use super::surrogate::{CompartmentPulse, PreparedPulse};
use super::{OccupantError, OccupantSettings, SurrogateParams};
use crate::domain::{CrashKey, GridLevels, Label};
use crate::dummy::DummyTable;
use crate::table::{Columns, TableError};

/// The compartment pulse of every crash key of a `pulses` table (rows of one key in time
/// order, as the vehicle stage writes them). `path` labels errors.
pub(crate) fn pulses_by_key(
    pulses: &DataFrame,
    path: &Path,
) -> Result<BTreeMap<CrashKey, CompartmentPulse>, OccupantError> {
    let keys = crash_keys(pulses, path)?;
    let c = Columns::new(pulses, path);
    let t = c.f64_required("t_s")?;
    let a = c.f64_required("accel_g")?;
    let mut out: BTreeMap<CrashKey, CompartmentPulse> = BTreeMap::new();
    for (r, key) in keys.into_iter().enumerate() {
        let p = out.entry(key).or_insert_with(|| CompartmentPulse {
            t_s: Vec::new(),
            decel_g: Vec::new(),
        });
        // a NaN time is out of order too
        if p.t_s
            .last()
            .is_some_and(|&last| t[r].partial_cmp(&last) != Some(std::cmp::Ordering::Greater))
        {
            return Err(TableError::Column {
                path: path.to_path_buf(),
                column: "t_s".into(),
                problem: format!(
                    "row {}: time {} does not follow its crash's previous sample {}",
                    r + 1,
                    t[r],
                    p.t_s[p.t_s.len() - 1]
                ),
            }
            .into());
        }
        p.t_s.push(t[r]);
        p.decel_g.push(a[r]);
    }
    Ok(out)
}

/// One crash (index into the prepared pulses) and configuration: each target's (surrogate,
/// predicted) pair, in [`Target::ALL`] order.
type CheckRow = (usize, super::surrogate::OccupantConfig, [(f64, f64); 5]);

/// `approx_check.parquet`: for every crash of the grid and every configuration of its vehicle
/// class, each target from the surrogate run on the crash's own pulse and from the fitted
/// function on its features, on the fitted scale (ln for HIC and femur load, floored as the
/// fits are). Refused when the functions were fitted on test results, which the surrogate
/// would not reproduce.
pub fn grid_check(
    settings: &OccupantSettings,
    grid: &GridLevels,
    pulses: &DataFrame,
    pulse_features: &DataFrame,
    fns: &ApproxFunctions,
    base_dir: &Path,
    progress: &ProgressBar,
) -> Result<DataFrame, OccupantError> {
    if let Some(csv) = &settings.training {
        return Err(OccupantError::Check(format!(
            "the approximating functions were fitted on test results ({}), not on the surrogate: \
             there is no surrogate to hold them against",
            csv.display()
        )));
    }
    let params =
        SurrogateParams::load_or_embedded(settings.resolved(base_dir).surrogate.as_deref())?;
    let dummies = DummyTable::embedded();
    let configs = grid_configs(grid);
    let models = surrogate_models(&params, &dummies, &configs, params.precrash.as_ref());
    let by_key = pulses_by_key(pulses, Path::new(crate::layout::PULSES))?;
    let features = features_by_key(pulse_features)?;
    let Some(any_model) = models.values().next() else {
        return Err(OccupantError::Check(
            "the grid has no occupant configuration".into(),
        ));
    };
    let keys: Vec<&CrashKey> = by_key.keys().collect();
    let prepared: Vec<PreparedPulse> = by_key
        .values()
        .map(|p| PreparedPulse::new(p, any_model))
        .collect::<Result<_, OccupantError>>()?;
    let jobs: Vec<(usize, &super::surrogate::OccupantConfig)> = keys
        .iter()
        .enumerate()
        .flat_map(|(i, k)| {
            configs
                .iter()
                .filter(move |c| c.vehicle == k.vehicle)
                .map(move |c| (i, c))
        })
        .collect();
    progress.set_length(jobs.len() as u64);
    progress.set_position(0);
    progress.set_message("surrogate on the grid's pulses");
    // each pulse's configurations run in lockstep (`lanes::run_jobs`), rows in the jobs' order
    let runs: Vec<(&super::surrogate::Model, usize)> =
        jobs.iter().map(|&(i, cfg)| (&models[cfg], i)).collect();
    let rows: Vec<CheckRow> = super::lanes::run_jobs(&runs, &prepared, progress, |j, r| {
        let (i, cfg) = jobs[j];
        let key = keys[i];
        let x = features.get(key).ok_or_else(|| {
            OccupantError::MissingPulse(format!(
                "{}/{}/{}/speed {}",
                key.mode, key.vehicle, key.partner, key.speed_index
            ))
        })?;
        let obs = Observation {
            cfg: *cfg,
            x: *x,
            hic15: r.hic15.value,
            hic36: r.hic36.value,
            chest_g: r.chest_g,
            chest_d_mm: r.chest_d_mm,
            femur_kn: Some(r.femur_kn),
        };
        let mut pairs = [(0.0, 0.0); 5];
        for (slot, t) in pairs.iter_mut().zip(Target::ALL) {
            // every target of a surrogate observation has a value
            let y = obs.y(t).unwrap_or(f64::NAN);
            *slot = (y, fns.linear(cfg, t, x)?);
        }
        Ok((i, *cfg, pairs))
    })?;

    let n = rows.len() * Target::ALL.len();
    let mut cols: [Vec<&'static str>; 8] = Default::default();
    let mut speed = Vec::with_capacity(n);
    let (mut surr, mut pred) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for (i, cfg, pairs) in &rows {
        let key = keys[*i];
        for (t, (y, p)) in Target::ALL.iter().zip(pairs) {
            for (col, v) in cols.iter_mut().zip([
                key.mode.as_str(),
                key.vehicle.as_str(),
                key.partner.as_str(),
                cfg.size.as_str(),
                cfg.seat.as_str(),
                cfg.belt.as_str(),
                cfg.airbag.as_str(),
                t.as_str(),
            ]) {
                col.push(v);
            }
            speed.push(key.speed_index as i32);
            surr.push(*y);
            pred.push(*p);
        }
    }
    let error: Vec<f64> = pred.iter().zip(&surr).map(|(p, y)| p - y).collect();
    let [mode, vehicle, partner, size, seat, belt, airbag, target] = cols;
    Ok(df!(
        "mode" => mode,
        "vehicle" => vehicle,
        "partner" => partner,
        "speed_index" => speed,
        "size" => size,
        "seat" => seat,
        "belt" => belt,
        "airbag" => airbag,
        "target" => target,
        "surrogate" => surr,
        "predicted" => pred,
        "error" => error,
    )?)
}

/// One target's summary of an `approx_check` table.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckSummary {
    pub target: String,
    pub n: usize,
    /// Median and 95th percentile of |error| (nearest rank), root mean square and mean.
    pub median_abs: f64,
    pub p95_abs: f64,
    pub rms: f64,
    pub bias: f64,
}

/// Each target's error summary, in the fits' target order. `path` labels errors.
pub fn summarise(check: &DataFrame, path: &Path) -> Result<Vec<CheckSummary>, OccupantError> {
    let c = Columns::new(check, path);
    let target = c.str("target")?;
    let error = c.f64_required("error")?;
    let mut out = Vec::new();
    for t in Target::ALL {
        let e: Vec<f64> = (0..check.height())
            .filter(|&r| target[r].as_deref() == Some(t.as_str()))
            .map(|r| error[r])
            .collect();
        if e.is_empty() {
            continue;
        }
        let mut abs: Vec<f64> = e.iter().map(|v| v.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let n = e.len();
        let rank = |q: f64| abs[((q * n as f64).ceil() as usize).clamp(1, n) - 1];
        out.push(CheckSummary {
            target: t.as_str().to_string(),
            n,
            median_abs: rank(0.5),
            p95_abs: rank(0.95),
            rms: (e.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt(),
            bias: e.iter().sum::<f64>() / n as f64,
        });
    }
    Ok(out)
}

/// Each target's leave-one-out RMSE pooled over its fits, √(Σ nᵢ·LOOᵢ² / Σ nᵢ): the RMS of
/// every PRESS residual on the designed pulses, the in-design error the check's out-of-design
/// RMS (pooled the same way over configurations) is read against.
pub fn loo_rmse_pooled(
    fits: &DataFrame,
    path: &Path,
) -> Result<BTreeMap<String, f64>, OccupantError> {
    let c = Columns::new(fits, path);
    let target = c.str("target")?;
    let n = c.f64_required("n")?;
    let loo = c.f64_required("loo_rmse")?;
    let mut by: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    for r in 0..fits.height() {
        if let Some(t) = &target[r] {
            let e = by.entry(t.to_string()).or_default();
            e.0 += n[r] * loo[r] * loo[r];
            e.1 += n[r];
        }
    }
    Ok(by
        .into_iter()
        .filter(|(_, (_, w))| *w > 0.0)
        .map(|(t, (ss, w))| (t, (ss / w).sqrt()))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::{Mode, Partner, Seat, Size, VehicleClass};
    use crate::occupant::surrogate::Model;

    /// Functions with known coefficients: intercept `a`, every feature slope `b`.
    fn known_functions(configs: &[super::super::surrogate::OccupantConfig]) -> ApproxFunctions {
        let mut cols: [Vec<&'static str>; 6] = Default::default();
        for c in configs {
            for t in Target::ALL {
                for (col, v) in cols.iter_mut().zip([
                    c.vehicle.as_str(),
                    c.size.as_str(),
                    c.seat.as_str(),
                    c.belt.as_str(),
                    c.airbag.as_str(),
                    t.as_str(),
                ]) {
                    col.push(v);
                }
            }
        }
        let n = cols[0].len();
        let [vehicle, size, seat, belt, airbag, target] = cols;
        let mut df = df!(
            "vehicle" => vehicle, "size" => size, "seat" => seat, "belt" => belt,
            "airbag" => airbag, "target" => target,
            "intercept" => vec![1.5; n],
        )
        .unwrap();
        for f in super::super::approx::FEATURES {
            df.with_column(Column::new(format!("b_{f}").into(), vec![0.01; n]))
                .unwrap();
        }
        ApproxFunctions::from_table(&df, Path::new("fits")).unwrap()
    }

    /// Every row is the surrogate of its own crash and configuration, run again here on the
    /// sweep's subject pulse (not through the table), beside the known function at the
    /// crash's features; the error is their difference.
    #[test]
    fn each_row_is_its_crash_and_configuration_recomputed() {
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
        let grid = GridLevels {
            sizes: vec![Size::M50],
            seats: vec![Seat::Driver],
            ..GridLevels::default()
        };
        let vs = crate::vehicle::VehicleSettings::default();
        let bar = ProgressBar::hidden();
        let sweep = crate::vehicle::run_sweep(&vs, &grid, &base, &bar).unwrap();
        let configs = grid_configs(&grid);
        let fns = known_functions(&configs);
        let settings = OccupantSettings::default();
        let df = grid_check(
            &settings,
            &grid,
            &sweep.pulses,
            &sweep.pulse_features,
            &fns,
            &base,
            &bar,
        )
        .unwrap();
        let per_class = configs.len() / 2;
        assert_eq!(
            df.height(),
            sweep.subjects.len() * per_class * Target::ALL.len()
        );

        let params = SurrogateParams::embedded();
        let dummies = DummyTable::embedded();
        let c = Columns::new(&df, Path::new("approx_check"));
        let (mode, vehicle, partner): (Vec<Mode>, Vec<VehicleClass>, Vec<Partner>) = (
            c.label("mode").unwrap(),
            c.label("vehicle").unwrap(),
            c.label("partner").unwrap(),
        );
        let speed = c.i64("speed_index").unwrap();
        let belt: Vec<crate::domain::Belt> = c.label("belt").unwrap();
        let airbag: Vec<crate::domain::Airbag> = c.label("airbag").unwrap();
        let target = c.str("target").unwrap();
        let (surr, pred, err) = (
            c.f64_required("surrogate").unwrap(),
            c.f64_required("predicted").unwrap(),
            c.f64_required("error").unwrap(),
        );
        let mut checked = 0;
        // every 7th row: all targets, modes, classes and restraints come up
        for r in (0..df.height()).step_by(7) {
            let key = CrashKey {
                mode: mode[r],
                vehicle: vehicle[r],
                partner: partner[r],
                speed_index: speed[r].unwrap() as usize,
            };
            let subject = sweep.subjects.iter().find(|s| s.key == key).unwrap();
            let cfg = super::super::surrogate::OccupantConfig {
                vehicle: vehicle[r],
                size: Size::M50,
                seat: Seat::Driver,
                belt: belt[r],
                airbag: airbag[r],
            };
            let m = Model::new(&params, dummies.get(cfg.size), &cfg)
                .after_precrash(params.precrash.as_ref().unwrap());
            let resp = m.run(&CompartmentPulse::from_subject(subject)).unwrap();
            let t = target[r].as_deref().unwrap();
            let y = match t {
                "ln_hic15" => resp.hic15.value.max(1.0).ln(),
                "ln_hic36" => resp.hic36.value.max(1.0).ln(),
                "chest_g" => resp.chest_g,
                "chest_d_mm" => resp.chest_d_mm,
                "ln_femur_kn" => resp.femur_kn.max(super::super::approx::FEMUR_FLOOR_KN).ln(),
                other => panic!("target {other}"),
            };
            assert_eq!(surr[r], y, "row {r}: {key:?} {cfg:?} {t}");
            let f = &subject.features;
            let x = [
                f.delta_v_kph,
                f.peak_g,
                f.t_peak_ms,
                f.peak_disp_m,
                f.t_peak_disp_ms,
            ];
            let expected = 1.5 + 0.01 * x.iter().sum::<f64>();
            assert!(
                (pred[r] - expected).abs() < 1e-12 * expected.abs(),
                "row {r}"
            );
            assert_eq!(err[r], pred[r] - surr[r]);
            checked += 1;
        }
        assert!(checked > 100, "{checked}");

        // one figure per charted response, each with every comparison of its target
        let figures = super::super::figures::check_figures(&df, Path::new("approx_check")).unwrap();
        assert_eq!(figures.len(), 3);
        let n = sweep.subjects.len() * per_class;
        for (name, svg) in &figures {
            assert!(name.starts_with("approx_check_") && name.ends_with(".svg"));
            assert!(svg.contains(&format!("({n} comparisons)")), "{name}");
        }

        // functions fitted on test results have no surrogate to be held against
        let trained = OccupantSettings {
            training: Some("tests.csv".into()),
            ..OccupantSettings::default()
        };
        let e = grid_check(
            &trained,
            &grid,
            &sweep.pulses,
            &sweep.pulse_features,
            &fns,
            &base,
            &bar,
        )
        .unwrap_err();
        assert!(e.to_string().contains("test results"), "{e}");
    }

    #[test]
    fn summary_ranks_and_moments() {
        let df = df!(
            "target" => ["chest_g"; 4],
            "error" => [1.0, -2.0, 3.0, -4.0],
        )
        .unwrap();
        let s = summarise(&df, Path::new("t")).unwrap();
        assert_eq!(s.len(), 1);
        let s = &s[0];
        assert_eq!((s.n, s.median_abs, s.p95_abs), (4, 2.0, 4.0));
        assert!((s.rms - (30.0f64 / 4.0).sqrt()).abs() < 1e-12);
        assert!((s.bias + 0.5).abs() < 1e-12);
    }

    #[test]
    fn pooled_loo_weights_each_fit_by_its_observations() {
        let df = df!(
            "target" => ["chest_g", "chest_g", "ln_hic36"],
            "n" => [10u32, 30, 5],
            "loo_rmse" => [1.0, 2.0, 0.5],
        )
        .unwrap();
        let p = loo_rmse_pooled(&df, Path::new("f")).unwrap();
        assert!((p["chest_g"] - ((10.0 + 30.0 * 4.0) / 40.0f64).sqrt()).abs() < 1e-12);
        assert!((p["ln_hic36"] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn pulses_out_of_time_order_are_refused_with_their_row() {
        let df = df!(
            "mode" => ["single"; 3],
            "vehicle" => ["car"; 3],
            "partner" => ["none"; 3],
            "speed_index" => [0i32; 3],
            "t_s" => [0.0, 0.001, 0.001],
            "accel_g" => [0.0, 1.0, 2.0],
        )
        .unwrap();
        let e = pulses_by_key(&df, Path::new("pulses.parquet")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("pulses.parquet") && msg.contains("row 3"),
            "{msg}"
        );
    }
}
