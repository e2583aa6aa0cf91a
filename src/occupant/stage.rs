//! The occupant stage: training observations (the surrogate on the designed pulses, or real
//! test results), the fitted approximating functions, the predicted response of every case
//! from its subject pulse's features, and the surrogate-vs-target plausibility table.

use indicatif::ProgressBar;
use polars::prelude::*;
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::Path;

use super::approx::{self, ApproxFunctions, Observation, FEATURES};
use super::calibrate::{self, CalibrationPulses, Check};
use super::design::{self, TrainingPulse};
use super::lanes;
use super::surrogate::{CompartmentPulse, Model, OccupantConfig, PreparedPulse};
use super::{training, OccupantError, OccupantSettings, SurrogateParams};
use crate::domain::{CrashKey, GridLevels, Label, Mode, Partner, VehicleClass};
use crate::dummy::DummyTable;
use crate::table::Columns;
use crate::vehicle::{self, VehicleSettings};

/// The stage's outputs.
pub struct OccupantTables {
    pub approx_fits: DataFrame,
    pub occupant_response: DataFrame,
    /// Surrogate vs target for every plausibility check (empty when trained on test results).
    pub plausibility: DataFrame,
    /// Predicted-vs-training figures of the fits, as (file name, SVG).
    pub(crate) figures: Vec<(String, String)>,
}

/// The occupant configurations of a grid.
pub(crate) fn grid_configs(grid: &GridLevels) -> Vec<OccupantConfig> {
    OccupantConfig::all()
        .into_iter()
        .filter(|c| {
            grid.vehicles.contains(&c.vehicle)
                && grid.sizes.contains(&c.size)
                && grid.seats.contains(&c.seat)
                && grid.belts.contains(&c.belt)
                && grid.airbags.contains(&c.airbag)
        })
        .collect()
}

/// The surrogate of every configuration, each starting the crash where `precrash` braking
/// leaves the occupant.
pub(crate) fn surrogate_models(
    params: &SurrogateParams,
    dummies: &DummyTable,
    configs: &[OccupantConfig],
    precrash: Option<&super::Precrash>,
) -> HashMap<OccupantConfig, Model> {
    configs
        .par_iter()
        .map(|c| {
            let m = Model::new(params, dummies.get(c.size), c);
            (*c, precrash.map_or(m.clone(), |b| m.after_precrash(b)))
        })
        .collect()
}

/// Run the surrogate of every configuration on every designed pulse of its vehicle class, each
/// run starting where `precrash` braking leaves the occupant (computed once per configuration).
pub(crate) fn surrogate_observations(
    params: &SurrogateParams,
    dummies: &DummyTable,
    configs: &[OccupantConfig],
    pulses: &[TrainingPulse],
    precrash: Option<&super::Precrash>,
    progress: &ProgressBar,
) -> Result<Vec<Observation>, OccupantError> {
    let models = surrogate_models(params, dummies, configs, precrash);
    let jobs: Vec<(&OccupantConfig, usize)> = configs
        .iter()
        .flat_map(|c| {
            pulses
                .iter()
                .enumerate()
                .filter(|(_, p)| p.vehicle == c.vehicle)
                .map(move |(k, _)| (c, k))
        })
        .collect();
    progress.set_length(jobs.len() as u64);
    progress.set_position(0);
    progress.set_message("surrogate runs");
    // every model of one parameter table shares the integration settings: prepare each pulse
    // once for all the configurations that run on it
    let Some(any_model) = models.values().next() else {
        return Ok(Vec::new());
    };
    let prepared: Vec<PreparedPulse> = pulses
        .par_iter()
        .map(|p| PreparedPulse::new(&p.pulse, any_model))
        .collect::<Result<_, _>>()?;
    // the configurations that run on one pulse go through it in lockstep (`lanes::run_jobs`)
    let runs: Vec<(&Model, usize)> = jobs.iter().map(|&(c, k)| (&models[c], k)).collect();
    lanes::run_jobs(&runs, &prepared, progress, |j, r| {
        let (cfg, k) = jobs[j];
        Ok(Observation {
            cfg: *cfg,
            x: pulses[k].features,
            hic15: r.hic15.value,
            hic36: r.hic36.value,
            chest_g: r.chest_g,
            chest_d_mm: r.chest_d_mm,
            femur_kn: Some(r.femur_kn),
        })
    })
}

/// The crash key of every row of a table with `mode`, `vehicle`, `partner` and `speed_index`
/// columns (`pulses`, `pulse_features`); `path` labels errors.
pub(crate) fn crash_keys(df: &DataFrame, path: &Path) -> Result<Vec<CrashKey>, OccupantError> {
    let c = Columns::new(df, path);
    let mode: Vec<Mode> = c.label("mode")?;
    let vehicle: Vec<VehicleClass> = c.label("vehicle")?;
    let partner: Vec<Partner> = c.label("partner")?;
    let speed = c.i64("speed_index")?;
    (0..df.height())
        .map(|r| {
            let s =
                speed[r]
                    .filter(|s| *s >= 0)
                    .ok_or_else(|| crate::table::TableError::Column {
                        path: path.to_path_buf(),
                        column: "speed_index".into(),
                        problem: format!("row {}: missing or negative", r + 1),
                    })?;
            Ok(CrashKey {
                mode: mode[r],
                vehicle: vehicle[r],
                partner: partner[r],
                speed_index: s as usize,
            })
        })
        .collect()
}

/// Features of every crash key in a `pulse_features` table.
pub(crate) fn features_by_key(
    pulse_features: &DataFrame,
) -> Result<HashMap<CrashKey, [f64; 5]>, OccupantError> {
    let path = Path::new("pulse_features.parquet");
    let keys = crash_keys(pulse_features, path)?;
    let c = Columns::new(pulse_features, path);
    let cols: Vec<Vec<f64>> = FEATURES
        .iter()
        .map(|n| c.f64_required(n))
        .collect::<Result<_, _>>()?;
    Ok(keys
        .into_iter()
        .enumerate()
        .map(|(r, key)| {
            (
                key,
                [cols[0][r], cols[1][r], cols[2][r], cols[3][r], cols[4][r]],
            )
        })
        .collect())
}

/// `occupant_response`: every case of the grid, predicted from its subject pulse's features.
pub fn predict_cases(
    fns: &ApproxFunctions,
    grid: &GridLevels,
    pulse_features: &DataFrame,
) -> Result<DataFrame, OccupantError> {
    let feats = features_by_key(pulse_features)?;
    let cases = grid.cases();
    let mut preds = Vec::with_capacity(cases.len());
    for case in &cases {
        let x = feats.get(&case.crash).ok_or_else(|| {
            OccupantError::MissingPulse(format!(
                "{}/{}/{}/speed {}",
                case.crash.mode, case.crash.vehicle, case.crash.partner, case.crash.speed_index
            ))
        })?;
        let cfg = OccupantConfig {
            vehicle: case.crash.vehicle,
            size: case.size,
            seat: case.seat,
            belt: case.belt,
            airbag: case.airbag,
        };
        preds.push(fns.predict(&cfg, x)?);
    }
    let s =
        |f: &dyn Fn(&crate::domain::Case) -> &'static str| cases.iter().map(f).collect::<Vec<_>>();
    Ok(df!(
        "case_id" => cases.iter().map(|c| c.case_id).collect::<Vec<_>>(),
        "mode" => s(&|c| c.crash.mode.as_str()),
        "vehicle" => s(&|c| c.crash.vehicle.as_str()),
        "partner" => s(&|c| c.crash.partner.as_str()),
        "speed_index" => cases.iter().map(|c| c.crash.speed_index as i32).collect::<Vec<_>>(),
        "seat" => s(&|c| c.seat.as_str()),
        "size" => s(&|c| c.size.as_str()),
        "belt" => s(&|c| c.belt.as_str()),
        "airbag" => s(&|c| c.airbag.as_str()),
        "age" => s(&|c| c.age.as_str()),
        "hic15" => preds.iter().map(|p| p.hic15).collect::<Vec<_>>(),
        "hic36" => preds.iter().map(|p| p.hic36).collect::<Vec<_>>(),
        "chest_g" => preds.iter().map(|p| p.chest_g).collect::<Vec<_>>(),
        "chest_d_mm" => preds.iter().map(|p| p.chest_d_mm).collect::<Vec<_>>(),
        "femur_kn" => preds.iter().map(|p| p.femur_kn).collect::<Vec<_>>(),
    )?)
}

/// The car barrier pulses of the plausibility checks, simulated with the vehicle settings.
pub fn calibration_pulses(
    vs: &VehicleSettings,
    base_dir: &Path,
) -> Result<CalibrationPulses, OccupantError> {
    let car = vehicle::sweep::load_model(vs, VehicleClass::Car, base_dir)?;
    let pulse = |kph: f64| -> Result<CompartmentPulse, OccupantError> {
        let run = vehicle::simulate_barrier(&car, kph, &vs.sim_options())?;
        let key = CrashKey {
            mode: Mode::Single,
            vehicle: VehicleClass::Car,
            partner: Partner::None,
            speed_index: 0,
        };
        Ok(CompartmentPulse::from_subject(&vehicle::sweep::subject(
            &run, 0, key, kph, kph,
        )?))
    };
    Ok(CalibrationPulses {
        barrier_56: pulse(56.0)?,
        barrier_48: pulse(48.0)?,
        severity: vec![
            (24.0, pulse(24.0)?),
            (32.0, pulse(32.0)?),
            (40.0, pulse(40.0)?),
        ],
    })
}

/// The plausibility table as a DataFrame.
pub(crate) fn checks_table(checks: &[Check]) -> Result<DataFrame, OccupantError> {
    Ok(df!(
        "check" => checks.iter().map(|c| c.check.clone()).collect::<Vec<_>>(),
        "condition" => checks.iter().map(|c| c.condition.clone()).collect::<Vec<_>>(),
        "surrogate" => checks.iter().map(|c| c.surrogate).collect::<Vec<_>>(),
        "target_low" => checks.iter().map(|c| c.target_low).collect::<Vec<_>>(),
        "target_high" => checks.iter().map(|c| c.target_high).collect::<Vec<_>>(),
        "source" => checks.iter().map(|c| c.source.clone()).collect::<Vec<_>>(),
        "pass" => checks.iter().map(|c| c.pass).collect::<Vec<_>>(),
        "known_miss" => checks.iter().map(|c| c.known_miss.clone()).collect::<Vec<_>>(),
    )?)
}

/// The occupant stage. `settings` paths are resolved against `base_dir`.
pub fn run(
    settings: &OccupantSettings,
    vs: &VehicleSettings,
    grid: &GridLevels,
    pulse_features: &DataFrame,
    base_dir: &Path,
    progress: &ProgressBar,
) -> Result<OccupantTables, OccupantError> {
    let settings = settings.resolved(base_dir);
    let params = SurrogateParams::load_or_embedded(settings.surrogate.as_deref())?;
    let dummies = DummyTable::embedded();
    let (obs, plausibility) = match &settings.training {
        Some(csv) => (training::read_training_csv(csv)?, None),
        None => {
            let pulses =
                design::design_pulses(&settings.design, vs, &grid.vehicles, base_dir, progress)?;
            let obs = surrogate_observations(
                &params,
                &dummies,
                &grid_configs(grid),
                &pulses,
                params.precrash.as_ref(),
                progress,
            )?;
            let checks = calibrate::checks(&params, &dummies, &calibration_pulses(vs, base_dir)?)?;
            (obs, Some(checks))
        }
    };
    let fits = approx::fit_all(&obs)?;
    let fns = ApproxFunctions::from_fits(&fits);
    let figures = super::figures::quality_figures(&fns, &obs)?;
    Ok(OccupantTables {
        figures,
        approx_fits: approx::fits_table(&fits)?,
        occupant_response: predict_cases(&fns, grid, pulse_features)?,
        plausibility: checks_table(plausibility.as_deref().unwrap_or(&[]))?,
    })
}
