//! The harm-stage tables as a run writes them: each tagged with the pipeline it belongs to and
//! harm in fatal equivalents beside the counts (the baseline's and every scenario's alike).

use std::path::PathBuf;

use super::error::PipelineError;
use super::runner::Output;
use super::settings::Pipeline;
use crate::harm::outputs::{with_fatal_equivalents, with_scenario};
use crate::harm::HarmTables;
use crate::injury::DataTable;
use crate::layout;

/// The harm weights of a pipeline (`[injury] harm_weights`, else the embedded table) and the
/// file they came from, for the stage fingerprint.
pub(crate) fn harm_weights(p: &Pipeline) -> Result<(Vec<f64>, Option<PathBuf>), PipelineError> {
    let file = p.injury.resolved(&p.base_dir).harm_weights;
    let w = crate::injury::HarmWeights::load_or_embedded(file.as_deref())?;
    Ok((w.weights, file))
}

/// The tables of one harm evaluation, named under `prefix` (`""` or `scenarios/<name>/`),
/// tagged with `scenario` and with fatal equivalents in the harm-shaped tables.
pub(crate) fn harm_outputs(
    stage: &str,
    t: crate::harm::HarmTables,
    scenario: &str,
    weights: &[f64],
    prefix: &str,
) -> Result<Vec<(String, Output)>, PipelineError> {
    let err = |e: crate::harm::HarmError| PipelineError::in_stage(stage, e);
    let tag = |df| with_scenario(df, scenario).map_err(err);
    let fe = |df| with_fatal_equivalents(df, weights).map_err(err);
    let HarmTables {
        harm,
        validation,
        dose_response,
        region_coverage,
        fleet_mix,
        case_weights,
        cases,
        field_terms,
    } = t;
    let mut out = vec![
        (layout::HARM, tag(fe(harm)?)?),
        (layout::VALIDATION, tag(validation)?),
        (layout::DOSE_RESPONSE, tag(dose_response)?),
        (layout::REGION_COVERAGE, tag(region_coverage)?),
        (layout::HARM_CASE_WEIGHTS, tag(case_weights)?),
        (layout::HARM_CASES, tag(cases)?),
    ];
    if let Some(fm) = fleet_mix {
        out.push((layout::FLEET_MIX, tag(fe(fm)?)?));
    }
    // The field-fitted parameters are the run's, the same under every scenario: written once.
    if prefix.is_empty() {
        out.push((layout::FIELD_TERMS, tag(field_terms)?));
    }
    Ok(out
        .into_iter()
        .map(|(name, df)| (format!("{prefix}{name}"), Output::Table(df)))
        .collect())
}
