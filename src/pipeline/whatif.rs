//! The what-if stage: `whatif.html` from the run's case weights (`case_weights.parquet`), the
//! harm stage's per-case table (`harm_cases.parquet`: harm vectors and P(death | MAIS) as summed)
//! of the baseline and of every scenario that re-simulated vehicles on the baseline's case
//! weights, and the field's AIS 3+ intervals (`validation.parquet`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::error::PipelineError;
use super::runner::{Output, Run, StageReport};
use super::settings::Pipeline;
use crate::layout;
use crate::report::whatif::{Cases, FieldBand, Variant, WhatIfData};
use crate::table::{read_parquet, Columns};

fn stage_err(message: String) -> PipelineError {
    PipelineError::Stage {
        stage: "whatif".into(),
        message,
    }
}

/// A Polars error reading `case_weights.parquet`, as an error of the stage.
fn case_weights_err(source: polars::prelude::PolarsError) -> PipelineError {
    let e = crate::table::TableError::Polars {
        path: layout::CASE_WEIGHTS.into(),
        source,
    };
    PipelineError::in_stage("whatif", e)
}

/// Scenario folders whose harm vectors the page offers: re-simulated on the baseline's case
/// weights (a statistics change would be a different crash environment).
fn variant_dirs(out: &Path) -> Vec<(PathBuf, layout::ScenarioInfo)> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(out.join(layout::SCENARIOS_DIR))
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    dirs.sort();
    dirs.into_iter()
        .filter_map(|d| {
            let info: layout::ScenarioInfo = std::fs::read_to_string(d.join(layout::SCENARIO))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())?;
            (info.resimulated && !info.reweighted_field && d.join(layout::HARM_CASES).is_file())
                .then_some((d, info))
        })
        .collect()
}

fn variant(
    path: &Path,
    ids: &HashMap<i64, usize>,
    name: &str,
    label: String,
) -> Result<Variant, PipelineError> {
    let df = read_parquet(path)?;
    let c = Columns::new(&df, path);
    let id = c.i64("case_id")?;
    let n = ids.len();
    let (mut s, mut d) = (vec![f64::NAN; 7 * n], vec![0.0; 7 * n]);
    let mut seen = vec![false; n];
    for k in 0..7 {
        let sk = c.f64_required(&format!("s{k}"))?;
        let dk = c
            .f64(&format!("d{k}"))
            .unwrap_or_else(|_| vec![Some(0.0); df.height()]);
        for (r, i) in id.iter().enumerate() {
            let Some(&at) = i.and_then(|i| ids.get(&i)) else {
                return Err(stage_err(format!(
                    "{}: case {:?} is not in case_weights.parquet",
                    path.display(),
                    i
                )));
            };
            s[7 * at + k] = sk[r];
            d[7 * at + k] = dk[r].unwrap_or(0.0);
            seen[at] = true;
        }
    }
    if let Some(missing) = seen.iter().position(|x| !x) {
        return Err(stage_err(format!(
            "{}: has no row for the case in row {} of case_weights.parquet",
            path.display(),
            missing + 1
        )));
    }
    Ok(Variant {
        name: name.to_string(),
        label,
        s,
        d,
    })
}

fn field_bands(path: &Path) -> Vec<FieldBand> {
    let Ok(df) = read_parquet(path) else {
        return Vec::new();
    };
    let Ok(rows) = crate::report::validation::sample_all(df)
        .and_then(|d| crate::report::validation::read_rows(&d))
    else {
        return Vec::new();
    };
    rows.iter()
        .filter(|r| r.mais == crate::harm::SERIOUS_MIN_AIS && r.at_least.is_finite())
        .map(|r| FieldBand {
            mode: r.mode.clone(),
            vehicle: r.vehicle.clone(),
            partner: r.partner.clone(),
            share: r.at_least,
            lo: r.at_least_lo,
            hi: r.at_least_hi,
        })
        .collect()
}

/// The what-if stage (after the harm stage and the scenarios).
pub(crate) fn run_whatif(run: &mut Run, p: &Pipeline) -> Result<StageReport, PipelineError> {
    let out = run.out_dir().to_path_buf();
    let cw_path = out.join(layout::CASE_WEIGHTS);
    let base_cases = out.join(layout::HARM_CASES);
    let validation = out.join(layout::VALIDATION);
    let variants = variant_dirs(&out);
    let (weights, weights_file) = super::outputs::harm_weights(p)?;
    let mut inputs = vec![cw_path.clone(), base_cases.clone(), validation.clone()];
    for (d, _) in &variants {
        inputs.push(d.join(layout::HARM_CASES));
        inputs.push(d.join(layout::SCENARIO));
    }
    inputs.extend(weights_file);
    let ctx = super::report_context(p);
    let settings = (
        &ctx.title,
        ctx.synthetic,
        &p.harm.weights,
        &p.harm.fleet_mix.baseline_ltv_share,
        &weights,
    );
    run.stage("whatif", &inputs, &settings, |_bar| {
        let cw = read_parquet(&cw_path)?;
        let c = Columns::new(&cw, &cw_path);
        let case_id: Vec<i64> = c
            .i64("case_id")?
            .into_iter()
            .enumerate()
            .map(|(r, v)| {
                v.ok_or_else(|| {
                    stage_err(format!(
                        "case_weights.parquet: case_id null in row {}",
                        r + 1
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        let mut keys = Vec::new();
        for k in crate::domain::CASE_KEY_COLUMNS {
            let col = cw
                .column(k)
                .and_then(|x| x.cast(&polars::prelude::DataType::String))
                .map_err(case_weights_err)?;
            let vals: Vec<String> = col
                .str()
                .map_err(case_weights_err)?
                .iter()
                .map(|v| v.unwrap_or_default().to_string())
                .collect();
            keys.push(vals);
        }
        let cases = Cases {
            p: c.f64_required("p")?,
            annual: c.f64_required("annual_occupants")?,
            case_id,
            keys,
        };
        let ids: HashMap<i64, usize> = cases
            .case_id
            .iter()
            .enumerate()
            .map(|(i, id)| (*id, i))
            .collect();
        let mut vs = vec![variant(
            &base_cases,
            &ids,
            &p.name,
            "as simulated (the run's vehicles)".into(),
        )?];
        for (d, info) in &variants {
            let label = if info.description.is_empty() {
                format!("scenario {}", info.name)
            } else {
                format!("scenario {}: {}", info.name, info.description)
            };
            vs.push(variant(
                &d.join(layout::HARM_CASES),
                &ids,
                &info.name,
                label,
            )?);
        }
        let data = WhatIfData {
            title: ctx.title.clone(),
            data_label: String::new(),
            synthetic: ctx.synthetic,
            case_keys: WhatIfData::new_keys(),
            cases,
            variants: vs,
            harm_weights: weights.clone(),
            belt_rate: p.harm.weights.belt_rate,
            airbag_rate: p.harm.weights.airbag_rate,
            ltv_share: p.harm.weights.ltv_share,
            baseline_ltv_share: p.harm.fleet_mix.baseline_ltv_share,
            field: field_bands(&validation),
        };
        Ok(vec![(
            layout::WHATIF_HTML.to_string(),
            Output::File(crate::report::whatif::page(&data).into_bytes()),
        )])
    })
}
