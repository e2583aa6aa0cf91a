//! Harm stage: joins the case weights with the harm vectors and computes Harm = N Σ p_i s_i as
//! expected annual occupants per AIS level, by group ([`aggregate`]); compares the model with the
//! field tables ([`validation`]); reweights the case weights for scenarios — belt-use and air-bag
//! rates ([`weights`]) and fleet mix ([`fleet_mix`]); and tabulates scenario changes the way the
//! paper's Table 2 does ([`compare`]).

pub(crate) mod aggregate;
pub(crate) mod compare;
pub(crate) mod dose;
pub(crate) mod fleet_mix;
pub mod inputs;
pub(crate) mod lean;
pub(crate) mod outputs;
pub(crate) mod regions;
pub(crate) mod settings;
pub mod validation;
pub(crate) mod weights;

use polars::prelude::*;

use crate::layout;

pub(crate) use aggregate::harm_table;
pub use compare::{change_table, shift_table, TABLE2_COLUMNS};
pub use fleet_mix::{baseline_ltv_share, fleet_mix_sweep, reweight_fleet_mix};
pub use settings::{FleetMixSettings, HarmSettings, WeightSettings};
pub use validation::validation_table;
pub use weights::{apply_rates, set_level_rate};

/// AIS levels of a harm vector (s0..s6) and of the field tables.
pub const AIS_LEVELS: std::ops::RangeInclusive<i32> = 0..=6;
/// "Serious" injury in the paper's figures 5–11 and Table 2: AIS 3 and above.
pub(crate) const SERIOUS_MIN_AIS: i32 = 3;
/// Value of a marginalised group column (the field tables' convention).
pub(crate) const ALL: &str = "all";

/// Errors of the harm stage: each names the table, and the row or column, at fault.
#[derive(Debug, thiserror::Error)]
pub enum HarmError {
    #[error("{table}: {message}")]
    Input { table: String, message: String },
    #[error("{table}: column `{column}` {problem}")]
    Column {
        table: String,
        column: String,
        problem: String,
    },
    #[error(transparent)]
    Table(#[from] crate::table::TableError),
    #[error("[harm] settings: {0}")]
    Settings(String),
    #[error("harm stage: {0}")]
    Polars(#[from] PolarsError),
}

impl HarmError {
    pub(crate) fn input(table: &str, message: impl Into<String>) -> Self {
        HarmError::Input {
            table: table.to_string(),
            message: message.into(),
        }
    }
}

/// The stage's outputs.
#[derive(Debug, Clone)]
pub struct HarmTables {
    /// `harm.parquet`: expected annual occupants (and deaths) per AIS level by group (long).
    pub harm: DataFrame,
    /// `validation.parquet`: model against field for every sample and group of `field_mais`.
    pub validation: DataFrame,
    /// `dose_response.parquet`: model against field by delta-V band, belt, air bag and vehicle.
    pub dose_response: DataFrame,
    /// `region_coverage.parquet`: the share of the field's MAIS k+ each simulated region explains.
    pub(crate) region_coverage: DataFrame,
    /// `fleet_mix.parquet`: the harm table at each LTV fleet share of the sweep (empty sweep: `None`).
    pub fleet_mix: Option<DataFrame>,
    /// The case weights after the `[harm.weights]` adjustments (equal to the input without any).
    pub case_weights: DataFrame,
    /// `field_terms.parquet`: every field-fitted parameter the run applied, with its fit years.
    pub field_terms: DataFrame,
    /// Every case as summed (`harm_cases.parquet`): adjusted weight, s0..s6, d0..d6.
    pub(crate) cases: DataFrame,
}

/// What the harm stage reads.
pub struct HarmInputs<'a> {
    pub case_weights: &'a DataFrame,
    pub harm_vectors: &'a DataFrame,
    /// Every sample's field tables (the stats stage's `field_mais`, `field_dose`) and band
    /// weights (`case_bands`).
    pub field_mais: &'a DataFrame,
    pub field_dose: &'a DataFrame,
    pub case_bands: &'a DataFrame,
    pub calibration: &'a crate::field_fit::FieldCalibration,
}

/// Case weights (`case_weights.parquet`) with the `[harm.weights]` changes applied, as the harm
/// stage sums them.
pub(crate) fn adjusted_case_weights(
    settings: &HarmSettings,
    cw: &DataFrame,
) -> Result<DataFrame, HarmError> {
    Ok(adjusted(settings, &inputs::check_case_weights(cw)?)?.1)
}

/// The weight settings applied to checked case weights: rates, then the fleet share.
fn adjusted(settings: &HarmSettings, cw: &DataFrame) -> Result<(DataFrame, DataFrame), HarmError> {
    let rated = apply_rates(cw, &settings.weights)?;
    let out = match settings.weights.ltv_share {
        Some(s) => {
            let s0 = match settings.fleet_mix.baseline_ltv_share {
                Some(s0) => s0,
                None => baseline_ltv_share(&rated)?,
            };
            reweight_fleet_mix(&rated, s, s0)?
        }
        None => rated.clone(),
    };
    Ok((rated, out))
}

/// What every table of the stage starts from: the samples' band weights, the harm vectors
/// with the unsimulated regions' term and death columns, the case weights with the rates
/// applied (`rated`) and with every weight setting (`cw`), those joined with the vectors, and
/// the harm table.
struct Summed {
    samples: Vec<dose::SampleCases>,
    raw_hv: Option<DataFrame>,
    hv: DataFrame,
    checked: DataFrame,
    rated: DataFrame,
    cw: DataFrame,
    joined: DataFrame,
    harm: DataFrame,
}

fn summed(settings: &HarmSettings, inputs: &HarmInputs) -> Result<Summed, HarmError> {
    settings.validate()?;
    let cw = inputs::check_case_weights(inputs.case_weights)?;
    let samples = dose::read_case_bands(inputs.case_bands)?;
    let all = samples
        .iter()
        .find(|s| s.sample == "all")
        .ok_or_else(|| HarmError::input(layout::CASE_BANDS, "has no sample `all`"))?;
    // The run's case weights are the `all` sample's.
    let ids = cw.column("case_id")?.i64()?;
    let p = cw.column("p")?.f64()?;
    for (id, p) in ids.iter().zip(p.iter()) {
        let (id, p) = (id.unwrap_or_default(), p.unwrap_or_default());
        let q = all.cases.get(&id).map(|c| c.0);
        if q.is_none_or(|q| (q - p).abs() > 1e-12 * p.abs().max(1e-300)) {
            return Err(HarmError::input(
                layout::CASE_BANDS,
                format!("case {id}: sample `all` has p = {q:?}, case_weights.parquet {p} (were they written by the same stats run?)"),
            ));
        }
    }
    let death = all.death_given_level(&inputs.calibration.death);
    // The unsimulated regions' term joins the simulated regions' vectors first, so that every
    // table below (and the region coverage, which reads the per-region columns) sees MAIS with it.
    inputs::check_harm_vectors(inputs.harm_vectors)?;
    let with_term = match (
        settings.simulated_regions_only,
        &inputs.calibration.other_regions,
    ) {
        (false, Some(term)) => Some(all.with_other_regions(inputs.harm_vectors, term)?),
        _ => None,
    };
    let raw = with_term.as_ref().unwrap_or(inputs.harm_vectors);
    let hv = dose::with_death_columns(&inputs::check_harm_vectors(raw)?, &death)?;
    let checked = cw;
    let (rated, cw) = adjusted(settings, &checked)?;
    let joined = inputs::join_cases(&cw, &hv)?;
    let harm = harm_table(&joined)?;
    Ok(Summed {
        samples,
        raw_hv: with_term,
        hv,
        checked,
        rated,
        cw,
        joined,
        harm,
    })
}

/// The fleet-mix sweep by the replicates' array evaluator ([`lean::Plan::fleet_mix`]) where
/// it applies: the case weights summed as they are. It adds the same numbers in the same order
/// as [`fleet_mix_sweep`] (the uncertainty tests hold the two to the bit) without a Polars
/// join and aggregation per step. `None` sends the caller to the Polars path — also on an
/// error, so that the error a user sees is that path's.
fn lean_fleet_mix(settings: &HarmSettings, inputs: &HarmInputs) -> Option<DataFrame> {
    let plan = lean::Plan::new(
        settings,
        inputs.harm_vectors,
        inputs.calibration,
        inputs.case_weights,
        inputs.case_bands,
    )
    .ok()??;
    if !plan.takes_weights_as_they_are() {
        return None;
    }
    let rows = plan.read(inputs.case_weights, inputs.case_bands).ok()?;
    let parsed = plan.parse(&rows).ok()?;
    plan.fleet_mix(&parsed, parsed.weights()).ok()?
}

/// The harm table alone (`harm.parquet` without fatal equivalents): what a scenario's change
/// needs, without the validation, dose-response and fleet-mix tables.
pub(crate) fn harm_only(
    settings: &HarmSettings,
    inputs: &HarmInputs,
) -> Result<DataFrame, HarmError> {
    Ok(summed(settings, inputs)?.harm)
}

/// The harm stage: apply the weight settings, compute harm (and expected deaths) by group,
/// validate every sample against its field tables, the dose-response table, and the fleet-mix
/// sweep.
pub fn run(settings: &HarmSettings, inputs: &HarmInputs) -> Result<HarmTables, HarmError> {
    let (mut t, fleet_mix) = run_parts(settings, inputs)?;
    t.fleet_mix = fleet_mix?;
    Ok(t)
}

/// [`run`] with the fleet-mix sweep's own result apart: a survey replicate can lack a vehicle
/// pairing the sweep needs (a small sample's resample), which loses that replicate's sweep only.
pub(crate) fn run_parts(
    settings: &HarmSettings,
    inputs: &HarmInputs,
) -> Result<(HarmTables, Result<Option<DataFrame>, HarmError>), HarmError> {
    let Summed {
        samples,
        raw_hv,
        hv,
        checked,
        rated,
        cw,
        joined,
        harm,
    } = summed(settings, inputs)?;
    let raw_hv = raw_hv.as_ref().unwrap_or(inputs.harm_vectors);
    let mut validation = Vec::new();
    let mut joined_by_sample = Vec::new();
    for sc in &samples {
        let relation = inputs.calibration.relation(&sc.years.parse().map_err(
            |e: crate::years::YearsError| HarmError::input(layout::CASE_BANDS, e.to_string()),
        )?);
        let j = if sc.sample == "all" {
            joined.clone()
        } else {
            let base = inputs::check_case_weights(&sc.case_weights(&checked)?)?;
            inputs::join_cases(&adjusted(settings, &base)?.1, &hv)?
        };
        let h = if sc.sample == "all" {
            harm.clone()
        } else {
            harm_table(&j)?
        };
        validation.push(validation_table(&h, inputs.field_mais, &sc.sample, relation)?.lazy());
        joined_by_sample.push(j);
    }
    let validation = concat(validation, UnionArgs::default())?.collect()?;
    let models: Vec<dose::SampleModel> = samples
        .iter()
        .zip(&joined_by_sample)
        .map(|(cases, joined)| dose::SampleModel { cases, joined })
        .collect();
    let dose_response = dose::dose_response(inputs.field_dose, &models, inputs.calibration)?;
    let region_coverage = regions::region_coverage(&cw, raw_hv, inputs.field_mais)?;
    // The sweep starts from the baseline fleet (rates applied, fleet share not).
    let fleet_mix = if settings.fleet_mix.ltv_shares.is_empty() {
        Ok(None)
    } else {
        match lean_fleet_mix(settings, inputs) {
            Some(fm) => Ok(Some(fm)),
            None => fleet_mix_sweep(&rated, &hv, &settings.fleet_mix).map(Some),
        }
    };
    let applied = !settings.simulated_regions_only;
    let field_terms = inputs.calibration.parameters(applied, false)?;
    Ok((
        HarmTables {
            harm,
            validation,
            dose_response,
            region_coverage,
            fleet_mix: None,
            case_weights: cw,
            field_terms,
            cases: outputs::cases_table(&joined)?,
        },
        fleet_mix,
    ))
}
