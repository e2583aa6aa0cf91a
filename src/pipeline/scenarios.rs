//! Scenarios: pipeline files derived from the run's own (`base = "baseline.toml"`), listed under
//! `[harm] scenarios`, evaluated after the baseline into `scenarios/<name>/`. A scenario is a
//! change to the pipeline being run ([`Pipeline::load_onto`]): run with a variant of its base, it
//! applies its own keys to the variant's settings.
//!
//! What a scenario re-runs follows from what it changes. The crash environment — case weights and
//! field tables — is the baseline's unless the scenario changes the statistics side (input,
//! years, subset, grid, `[stats]`): a design change is evaluated over the same impact-speed
//! distribution. Harm vectors are the baseline's unless it changes the physics side (grid,
//! `[vehicle]`, `[occupant]`, `[injury]`), in which case vehicle → occupant → injury re-run in the
//! scenario's folder. The harm stage always runs with the scenario's `[harm]` settings. Its change
//! table compares with the baseline and, for a re-simulated scenario, also with the unmodified
//! vehicles under the scenario's own case weights (the paper's Table 2 reference: an LTV ×0.85
//! fleet against the unmodified fleet, both with air bags in every seat).

use polars::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

use super::error::PipelineError;
use super::runner::{Output, Run, RunOptions, StageReport};
use super::settings::Pipeline;
use super::{harm_inputs_in, HarmInputs};
use crate::harm;
use crate::layout;
use crate::report::scenarios::{REF_BASELINE, REF_UNMODIFIED};
use crate::table::read_parquet;

fn stage_err(stage: &str, message: String) -> PipelineError {
    PipelineError::Stage {
        stage: stage.to_string(),
        message,
    }
}

fn same<T: Serialize>(a: &T, b: &T) -> bool {
    serde_json::to_value(a).ok() == serde_json::to_value(b).ok()
}

/// Whether a scenario changes the statistics side of the baseline.
pub fn changes_statistics(base: &Pipeline, s: &Pipeline) -> bool {
    !(same(&base.input, &s.input)
        && same(&base.years, &s.years)
        && same(&base.subset, &s.subset)
        && same(&base.grid, &s.grid)
        && same(&base.stats, &s.stats)
        && base.raw_dir() == s.raw_dir())
}

/// Whether a scenario changes the physics side (and so its harm vectors).
pub fn changes_physics(base: &Pipeline, s: &Pipeline) -> bool {
    !(same(&base.grid, &s.grid)
        && same(&base.vehicle, &s.vehicle)
        && same(&base.occupant, &s.occupant)
        && same(&base.injury, &s.injury))
}

/// Load the scenarios a pipeline lists; a scenario's own scenario list is ignored.
pub fn load_scenarios(p: &Pipeline) -> Result<Vec<Pipeline>, PipelineError> {
    let mut out: Vec<Pipeline> = Vec::new();
    for f in &p.harm.scenarios {
        let mut s = Pipeline::load_onto(p.resolve(f), p)?;
        s.apply_overrides(&p.overrides);
        s.harm.scenarios.clear();
        if s.name == p.name {
            return Err(stage_err(
                "scenarios",
                format!(
                    "{}: a scenario needs its own `name` (it has the baseline's, `{}`)",
                    s.source.display(),
                    s.name
                ),
            ));
        }
        if out.iter().any(|o| o.name == s.name) {
            return Err(stage_err(
                "scenarios",
                format!("two scenarios are named `{}`", s.name),
            ));
        }
        out.push(s);
    }
    Ok(out)
}

/// The physics and statistics stages of a scenario, run in its own folder. The stage functions
/// are passed in so that this module does not depend on which stages exist.
pub struct Upstream<'a> {
    pub statistics: &'a StagesFn,
    pub physics: &'a StagesFn,
    /// The physics side predicting with approximating functions copied into the folder.
    pub physics_same_fits: &'a StagesFn,
}

/// A chain of stages run into a scenario's own folder.
pub(crate) type StagesFn = dyn Fn(&mut Run, &Pipeline) -> Result<Vec<StageReport>, PipelineError>;

/// Evaluate every scenario of `p` after the baseline has run in `run`.
pub fn run_scenarios(
    run: &mut Run,
    p: &Pipeline,
    opts: RunOptions,
    upstream: &Upstream,
) -> Result<Vec<StageReport>, PipelineError> {
    let mut reports = Vec::new();
    let base_inputs = harm_inputs_in(run.out_dir());
    let scenarios = load_scenarios(p)?;
    let names: Vec<String> = scenarios.iter().map(|s| s.name.clone()).collect();
    for s in scenarios {
        let rel = format!("{}/{}", layout::SCENARIOS_DIR, s.name);
        let stats = changes_statistics(p, &s);
        let physics = changes_physics(p, &s);
        let mut inputs = base_inputs.clone();
        if stats || physics {
            let sub = run.sub_run(&s, &rel, opts)?;
            reports.extend(rerun_upstream(
                sub,
                run.out_dir(),
                (p, &s),
                (stats, physics),
                upstream,
                &mut inputs,
            )?);
        } else {
            // Nothing re-runs for it now: what an earlier version of it re-ran there goes.
            run.remove_sub_run(&rel)?;
        }
        let prefix = format!("{rel}/");
        let stage = format!("scenario {}", s.name);
        let info = layout::ScenarioInfo {
            name: s.name.clone(),
            description: s.description.clone(),
            file: s.source.display().to_string(),
            resimulated: physics,
            reweighted_field: stats,
        };
        let (calibration, cal_file) = super::field_calibration(&s)?;
        let (weights, weights_file) = super::outputs::harm_weights(&s)?;
        let tagged = |df: DataFrame| {
            harm::outputs::with_scenario(df, &s.name)
                .map_err(|e| PipelineError::in_stage(&stage, e))
        };
        let mut files_in = inputs.paths();
        files_in.push(run.path(layout::HARM));
        files_in.push(run.path(layout::HARM_CASE_WEIGHTS));
        files_in.push(base_inputs.harm_vectors.clone());
        files_in.extend(cal_file);
        files_in.extend(weights_file);
        let settings = (s.harm.stage_fingerprint(), &info, &weights);
        let base_case_weights = run.path(layout::HARM_CASE_WEIGHTS);
        let r = run.stage(&stage, &files_in, &settings, |bar| {
            bar.set_length(3);
            let t = inputs
                .read()
                .map_err(|e| PipelineError::in_stage(&stage, e))?;
            let tables = harm::run(&s.harm, &t.inputs(&calibration))
                .map_err(|e| PipelineError::in_stage(&stage, e))?;
            bar.inc(1);
            let change = change_tables(
                &stage,
                &s,
                &tables.harm,
                (&t, &calibration),
                &base_inputs,
                physics,
            )?;
            bar.inc(1);
            // A weights-only scenario: where it moves occupants, level by level.
            let shift = if !physics && !stats {
                let base_cw = read_parquet(&base_case_weights)?;
                Some(
                    harm::shift_table(&base_cw, &tables.case_weights, &t.harm_vectors)
                        .map_err(|e| PipelineError::in_stage(&stage, e))?,
                )
            } else {
                None
            };
            let mut out = vec![
                (
                    format!("{prefix}{}", layout::CHANGE),
                    Output::Table(tagged(change)?),
                ),
                (
                    format!("{prefix}{}", layout::SCENARIO),
                    Output::File(serde_json::to_vec_pretty(&info).unwrap_or_default()),
                ),
            ];
            if let Some(sh) = shift {
                out.push((
                    format!("{prefix}{}", layout::SHIFT),
                    Output::Table(tagged(sh)?),
                ));
            }
            out.extend(super::outputs::harm_outputs(
                &stage, tables, &s.name, &weights, &prefix,
            )?);
            bar.inc(1);
            Ok(out)
        })?;
        reports.push(r);
    }
    remove_other_scenarios(run.out_dir(), &names)?;
    Ok(reports)
}

/// The change table of scenario `s`, whose harm is `harm`: against the baseline's harm, and for
/// a re-simulated scenario (`physics`) also against the unmodified vehicles under this
/// scenario's weights, from its harm stage's input tables `t` with their field calibration.
fn change_tables(
    stage: &str,
    s: &Pipeline,
    harm: &DataFrame,
    (t, calibration): (&super::HarmInputTables, &crate::field_fit::FieldCalibration),
    base_inputs: &HarmInputs,
    physics: bool,
) -> Result<DataFrame, PipelineError> {
    let baseline_harm = read_parquet(run_path(base_inputs, layout::HARM))?;
    let mut change = tag(
        harm::change_table(harm, &baseline_harm).map_err(|e| PipelineError::in_stage(stage, e))?,
        REF_BASELINE,
    )?;
    if physics {
        // The unmodified vehicles under this scenario's weights.
        let base_hv = read_parquet(&base_inputs.harm_vectors)?;
        let reference_inputs = harm::HarmInputs {
            harm_vectors: &base_hv,
            ..t.inputs(calibration)
        };
        // only its harm table: the validation, dose-response and coverage tables of the
        // unmodified vehicles are no output
        let reference = harm::harm_only(&s.harm, &reference_inputs)
            .map_err(|e| PipelineError::in_stage(stage, e))?;
        let c = tag(
            harm::change_table(harm, &reference).map_err(|e| PipelineError::in_stage(stage, e))?,
            REF_UNMODIFIED,
        )?;
        change = change
            .vstack(&c)
            .map_err(|e| PipelineError::in_stage(stage, e))?;
    }
    Ok(change)
}

/// Re-run in `sub`, the scenario's folder, what scenario `s` changes against the baseline `p`
/// (its statistics, its physics or both, per `(stats, physics)`), and point `inputs` at what
/// they wrote; returns their reports, named by the scenario (their own manifest is in the
/// scenario folder). `base` is the baseline's folder.
fn rerun_upstream(
    mut sub: Run,
    base: &std::path::Path,
    (p, s): (&Pipeline, &Pipeline),
    (stats, physics): (bool, bool),
    upstream: &Upstream,
    inputs: &mut HarmInputs,
) -> Result<Vec<StageReport>, PipelineError> {
    let dir = sub.out_dir().to_path_buf();
    let mut sub_reports = Vec::new();
    if stats {
        // Statistics read the simulated delta-Vs: give them the baseline's unless re-simulated.
        if !physics {
            copy_into(base, &dir, layout::PULSE_FEATURES)?;
        }
        sub_reports.extend((upstream.statistics)(&mut sub, s)?);
        inputs.case_weights = dir.join(layout::CASE_WEIGHTS);
        inputs.field_mais = dir.join(layout::FIELD_MAIS);
        inputs.field_dose = dir.join(layout::FIELD_DOSE);
        inputs.case_bands = dir.join(layout::CASE_BANDS);
    }
    if physics {
        // A vehicle-design change keeps the baseline's approximating functions (the
        // paper's LTV study): refitting them on pulses designed around the modified model
        // would move the responses of vehicles the scenario did not touch.
        let same_fits = same(&p.occupant, &s.occupant)
            && same(&p.grid, &s.grid)
            && base.join(layout::APPROX_FITS).is_file();
        if same_fits {
            copy_into(base, &dir, layout::APPROX_FITS)?;
            sub_reports.extend((upstream.physics_same_fits)(&mut sub, s)?);
        } else {
            sub_reports.extend((upstream.physics)(&mut sub, s)?);
        }
        inputs.harm_vectors = dir.join(layout::HARM_VECTORS);
    }
    sub.finish()?;
    Ok(sub_reports
        .into_iter()
        .map(|mut r| {
            r.stage = format!("{} {}", s.name, r.stage);
            r
        })
        .collect())
}

/// Remove the folders of scenarios no longer listed, so the run's folder holds this run only.
fn remove_other_scenarios(out: &std::path::Path, names: &[String]) -> Result<(), PipelineError> {
    let dir = out.join(layout::SCENARIOS_DIR);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(());
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if e.path().is_dir() && !names.contains(&name) {
            std::fs::remove_dir_all(e.path()).map_err(|source| PipelineError::Io {
                path: e.path(),
                source,
            })?;
        }
    }
    Ok(())
}

/// The baseline harm table sits beside the baseline's harm vectors.
fn run_path(base: &HarmInputs, name: &str) -> PathBuf {
    base.harm_vectors
        .parent()
        .map(|d| d.join(name))
        .unwrap_or_else(|| PathBuf::from(name))
}

fn tag(df: DataFrame, reference: &str) -> Result<DataFrame, PipelineError> {
    let n = df.height();
    let mut df = df;
    df.insert_column(0, Column::new("reference".into(), vec![reference; n]))
        .map_err(|e| PipelineError::in_stage("scenarios", e))?;
    Ok(df)
}

fn copy_into(
    from: &std::path::Path,
    to: &std::path::Path,
    name: &str,
) -> Result<(), PipelineError> {
    std::fs::create_dir_all(to).map_err(|source| PipelineError::Io {
        path: to.to_path_buf(),
        source,
    })?;
    let src = from.join(name);
    let bytes = std::fs::read(&src).map_err(|source| PipelineError::Io { path: src, source })?;
    let mut set = crate::table::OutputSet::new();
    set.bytes(to.join(name), &bytes)?;
    set.commit()?;
    Ok(())
}

#[cfg(test)]
mod override_tests {
    use super::*;
    use crate::pipeline::settings::Overrides;

    #[test]
    fn scenarios_inherit_the_command_line_inputs() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("base.toml"),
            "name = \"b\"\nyears = \"2005-2011\"\n[harm]\nscenarios = [\"s.toml\"]\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join("s.toml"),
            "base = \"base.toml\"\nname = \"s\"\n[vehicle]\nltv_stiffness = 0.85\n",
        )
        .unwrap();
        let mut p = Pipeline::load(dir.path().join("base.toml")).unwrap();
        let o = Overrides {
            raw: Some(dir.path().join("real")),
            years: Some("2009".parse().unwrap()),
        };
        p.apply_overrides(&o);
        let s = load_scenarios(&p).unwrap();
        assert_eq!(s[0].raw_dir(), dir.path().join("real"));
        assert_eq!(s[0].years.as_slice(), &[2009]);
        assert!(!s[0].input.synthesize_if_missing);
        // Same inputs as the baseline: the scenario reuses the baseline's statistics.
        assert!(!changes_statistics(&p, &s[0]));
    }

    #[test]
    fn a_scenario_changes_the_variant_it_is_run_with_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let w = |f: &str, t: &str| std::fs::write(dir.path().join(f), t).unwrap();
        w(
            "base.toml",
            "name = \"b\"\nyears = \"2005-2011\"\n[harm]\nscenarios = [\"s.toml\"]\n",
        );
        w(
            "s.toml",
            "base = \"base.toml\"\nname = \"s\"\n[vehicle]\nltv_stiffness = 0.85\n",
        );
        // a variant of the baseline with another surrogate table and years
        w(
            "variant.toml",
            "base = \"base.toml\"\nname = \"v\"\nyears = \"2009\"\n[occupant]\nsurrogate = \"x.toml\"\n",
        );
        let v = Pipeline::load(dir.path().join("variant.toml")).unwrap();
        let s = load_scenarios(&v).unwrap();
        assert_eq!(s[0].name, "s");
        assert_eq!(s[0].occupant.surrogate, v.occupant.surrogate);
        assert_eq!(s[0].years.as_slice(), &[2009]);
        assert_eq!(s[0].vehicle.ltv_stiffness, 0.85);
        // only the vehicle side differs from the variant
        assert!(!changes_statistics(&v, &s[0]));
        let mut back = s[0].clone();
        back.vehicle = v.vehicle.clone();
        assert!(!changes_physics(&v, &back));

        // run with the baseline itself, the scenario is its plain file
        let b = Pipeline::load(dir.path().join("base.toml")).unwrap();
        let mut plain = Pipeline::load(dir.path().join("s.toml")).unwrap();
        plain.harm.scenarios.clear();
        let s = load_scenarios(&b).unwrap();
        assert_eq!(
            serde_json::to_value(&s[0]).unwrap(),
            serde_json::to_value(&plain).unwrap()
        );

        // a scenario of an unrelated pipeline is an error naming both files
        w(
            "other.toml",
            "name = \"o\"\nyears = \"2005\"\n[harm]\nscenarios = [\"s.toml\"]\n",
        );
        let o = Pipeline::load(dir.path().join("other.toml")).unwrap();
        let e = load_scenarios(&o).unwrap_err().to_string();
        assert!(e.contains("s.toml") && e.contains("other.toml"), "{e}");
    }
}
