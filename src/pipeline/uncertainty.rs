//! The uncertainty stage in a run: gathers what the replicates re-evaluate — the statistics
//! stage's inputs, the baseline's and every scenario's harm vectors and settings — runs
//! [`crate::uncertainty`] and writes `uncertainty.parquet` and `scenario_intervals.parquet`.
//! With `[uncertainty] replicates = 0` the stage does not run and its tables go.

use std::collections::HashMap;
use std::time::Instant;

use polars::prelude::DataFrame;

use super::error::PipelineError;
use super::runner::{Output, Run, StageReport};
use super::scenarios::{changes_physics, changes_statistics, load_scenarios};
use super::settings::Pipeline;
use super::StatsJob;
use crate::layout;
use crate::table::read_parquet;
use crate::uncertainty::{Job, ScenarioJob};

const STAGE: &str = "uncertainty";

/// A scenario's tables and settings, read from its folder.
struct ScenarioInputs {
    pipeline: Pipeline,
    physics: bool,
    harm_vectors: Option<DataFrame>,
    calibration: crate::field_fit::FieldCalibration,
    stats: Option<crate::stats::Prepared>,
}

/// Run the stage (or, with no replicates, remove its tables). Returns its report, if it ran.
pub fn run_uncertainty(run: &mut Run, p: &Pipeline) -> Result<Option<StageReport>, PipelineError> {
    if p.uncertainty.replicates == 0 {
        for f in [
            layout::UNCERTAINTY,
            layout::SCENARIO_INTERVALS,
            layout::UNCERTAINTY_JSON,
        ] {
            let path = run.path(f);
            if path.is_file() {
                std::fs::remove_file(&path).map_err(|source| PipelineError::Io { path, source })?;
            }
        }
        return Ok(None);
    }
    let dir = run.out_dir().to_path_buf();
    let job = StatsJob::new(&dir, p)?;
    let (_, cal_file) = super::field_calibration(p)?;
    let (weights, weights_file) = super::outputs::harm_weights(p)?;
    let scenarios = load_scenarios(p)?;
    let mut files_in = job.files_in.clone();
    files_in.push(run.path(layout::HARM_VECTORS));
    files_in.extend(cal_file);
    files_in.extend(weights_file);
    let mut scenario_settings = Vec::new();
    for s in &scenarios {
        let sdir = dir.join(layout::SCENARIOS_DIR).join(&s.name);
        let physics = changes_physics(p, s);
        let stats = changes_statistics(p, s);
        if physics {
            files_in.push(sdir.join(layout::HARM_VECTORS));
        }
        if stats {
            files_in.extend(StatsJob::new(&sdir, s)?.files_in);
        }
        let (_, f) = super::field_calibration(s)?;
        files_in.extend(f);
        scenario_settings.push((s.name.clone(), s.harm.stage_fingerprint(), physics, stats));
    }
    let fingerprint = (
        &p.uncertainty,
        &job.settings,
        &p.grid,
        p.years.to_string(),
        &p.validation,
        p.harm.stage_fingerprint(),
        &p.name,
        &weights,
        scenario_settings,
    );
    let replicates = p.uncertainty.replicates;
    run.stage(STAGE, &files_in, &fingerprint, |bar| {
        let t0 = Instant::now();
        bar.set_length(replicates as u64 + 1);
        bar.set_message("preparing");
        let u = with_job(&dir, p, |job| {
            bar.inc(1);
            bar.set_message(format!("{replicates} replicates"));
            job.run(&p.uncertainty, &|| bar.inc(1))
                .map_err(PipelineError::stage_fn(STAGE))
        })?;
        let secs = t0.elapsed().as_secs_f64();
        if !bar.is_hidden() {
            bar.set_message(format!(
                "{replicates} replicates in {secs:.1} s ({:.0} ms each on {} threads)",
                1000.0 * secs / replicates as f64,
                rayon::current_num_threads()
            ));
        }
        Ok(vec![
            (
                layout::UNCERTAINTY_JSON.into(),
                Output::File(serde_json::to_vec_pretty(&u.design).unwrap_or_default()),
            ),
            (layout::UNCERTAINTY.into(), Output::Table(u.table)),
            (
                layout::SCENARIO_INTERVALS.into(),
                Output::Table(u.scenario_intervals),
            ),
        ])
    })
    .map(Some)
}

/// Build the stage's [`Job`] for the run in `dir` (its statistics prepared and warmed up, its
/// and its scenarios' harm vectors read) and call `f` with it.
fn with_job<R>(
    dir: &std::path::Path,
    p: &Pipeline,
    f: impl FnOnce(&Job) -> Result<R, PipelineError>,
) -> Result<R, PipelineError> {
    let (calibration, _) = super::field_calibration(p)?;
    let (weights, _) = super::outputs::harm_weights(p)?;
    let scenarios = load_scenarios(p)?;
    let mut prepared = StatsJob::new(dir, p)?.prepare(p)?;
    prepared.warm_up().map_err(PipelineError::stage_fn(STAGE))?;
    let harm_vectors = read_parquet(dir.join(layout::HARM_VECTORS))?;
    let inputs = scenario_inputs(dir, p, &scenarios)?;
    let keys = cluster_index(&prepared);
    let scenario_jobs = inputs
        .iter()
        .map(|si| ScenarioJob {
            name: si.pipeline.name.clone(),
            harm: &si.pipeline.harm,
            harm_vectors: si.harm_vectors.as_ref().unwrap_or(&harm_vectors),
            calibration: &si.calibration,
            physics: si.physics,
            stats: si.stats.as_ref().map(|sp| {
                let map = sp
                    .cluster_keys()
                    .iter()
                    .map(|k| keys.get(k).copied())
                    .collect();
                (sp, map)
            }),
        })
        .collect();
    let job = Job {
        name: p.name.clone(),
        stats: &prepared,
        harm: &p.harm,
        harm_vectors: &harm_vectors,
        calibration: &calibration,
        harm_weights: &weights,
        scenarios: scenario_jobs,
        lost_fleet_mix: Default::default(),
    };
    f(&job)
}

/// For the run in `dir` (its stages up to harm done): the largest difference, relative to
/// max(1, |value|), between the harm stage's tables of the full sample and the uncertainty
/// stage's lean evaluation of them (`None`: the lean path does not apply to this pipeline).
/// The stage itself refuses to run replicates if it exceeds 10⁻¹².
pub fn lean_check(dir: &std::path::Path, p: &Pipeline) -> Result<Option<f64>, PipelineError> {
    with_job(dir, p, |job| {
        job.lean_check().map_err(PipelineError::stage_fn(STAGE))
    })
}

/// Each baseline cluster's index by its key.
fn cluster_index(p: &crate::stats::Prepared) -> HashMap<String, usize> {
    p.cluster_keys()
        .into_iter()
        .enumerate()
        .map(|(i, k)| (k, i))
        .collect()
}

/// Every scenario's tables: its harm vectors if it re-simulated, its prepared statistics if it
/// changes them.
fn scenario_inputs(
    dir: &std::path::Path,
    p: &Pipeline,
    scenarios: &[Pipeline],
) -> Result<Vec<ScenarioInputs>, PipelineError> {
    let mut out = Vec::new();
    for s in scenarios {
        let sdir = dir.join(layout::SCENARIOS_DIR).join(&s.name);
        let physics = changes_physics(p, s);
        let harm_vectors = if physics {
            Some(read_parquet(sdir.join(layout::HARM_VECTORS))?)
        } else {
            None
        };
        let stats = if changes_statistics(p, s) {
            let mut prepared = StatsJob::new(&sdir, s)?.prepare(s)?;
            prepared.warm_up().map_err(PipelineError::stage_fn(STAGE))?;
            Some(prepared)
        } else {
            None
        };
        let (calibration, _) = super::field_calibration(s)?;
        out.push(ScenarioInputs {
            pipeline: s.clone(),
            physics,
            harm_vectors,
            calibration,
            stats,
        });
    }
    Ok(out)
}

/// The case weights of `n` survey-design replicates of the run in `dir` (the uncertainty
/// stage's replicates: same design, seed and warm-started statistics), each with the pipeline's
/// `[harm.weights]` changes applied as the harm stage applies them.
pub(crate) fn replicate_case_weights(
    dir: &std::path::Path,
    p: &Pipeline,
    n: usize,
) -> Result<Vec<DataFrame>, PipelineError> {
    let mut prepared = StatsJob::new(dir, p)?.prepare(p)?;
    prepared.warm_up().map_err(PipelineError::stage_fn(STAGE))?;
    let design =
        crate::uncertainty::replicates::rao_wu(&prepared.cluster_strata(), n, p.uncertainty.seed);
    crate::uncertainty::each_replicate(design.factors.len(), |r| {
        let core = prepared
            .replicate(&design.factors[r])
            .map_err(PipelineError::stage_fn(STAGE))?;
        crate::harm::adjusted_case_weights(&p.harm, &core.case_weights)
            .map_err(PipelineError::stage_fn(STAGE))
    })
    .into_iter()
    .collect()
}
