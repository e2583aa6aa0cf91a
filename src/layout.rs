//! The run folder's layout: the name of every table and document a run writes, the scenario
//! sub-folders and the record each scenario leaves in its folder. One ground-floor place, so
//! the stages that write a file, the runner that hashes it and the report that reads it agree
//! without importing each other.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A path written in a settings file, resolved against that file's folder `base` unless it is
/// absolute.
pub(crate) fn resolve_in(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

// ---- ingest ----
pub const OCCUPANTS: &str = "occupants.parquet";
pub(crate) const LEDGER: &str = "ledger.parquet";
pub(crate) const QUARANTINE: &str = "quarantine.parquet";
/// The ledger's CSV copy beside the report (for readers without Parquet).
pub(crate) const LEDGER_CSV: &str = "ledger.csv";

// ---- statistics ----
pub(crate) const CPT: &str = "cpt.parquet";
pub(crate) const PDF_FITS: &str = "pdf_fits.parquet";
pub const CASE_WEIGHTS: &str = "case_weights.parquet";
pub const FIELD_MAIS: &str = "field_mais.parquet";
pub const FIELD_DOSE: &str = "field_dose.parquet";
pub const CASE_BANDS: &str = "case_bands.parquet";
pub const FIELD_BELT_RATIO: &str = "field_belt_ratio.parquet";
/// The design of the field tables' design-based SEs and intervals, per sample.
pub const FIELD_DESIGN: &str = "field_design.parquet";
/// The statistics stage's figures of each fitted group: `stats_fit_<variable>_<group>.svg`.
pub(crate) const STATS_FIT_FIGURE_PREFIX: &str = "stats_fit_";

// ---- vehicle, occupant, injury ----
pub(crate) const PULSES: &str = "pulses.parquet";
pub const PULSE_FEATURES: &str = "pulse_features.parquet";
pub const APPROX_FITS: &str = "approx_fits.parquet";
pub(crate) const OCCUPANT_RESPONSE: &str = "occupant_response.parquet";
pub const OCCUPANT_CHECKS: &str = "occupant_checks.parquet";
pub const APPROX_QUALITY: &str = "approx_quality.md";
pub const HARM_VECTORS: &str = "harm_vectors.parquet";

// ---- harm ----
pub const HARM: &str = "harm.parquet";
pub(crate) const VALIDATION: &str = "validation.parquet";
pub(crate) const DOSE_RESPONSE: &str = "dose_response.parquet";
pub(crate) const REGION_COVERAGE: &str = "region_coverage.parquet";
/// The field-fitted parameters a run applied (harm stage).
pub const FIELD_TERMS: &str = "field_terms.parquet";
/// Harm stage: the unbelted/belted ratios, model against field.
pub(crate) const BELT_RATIO: &str = "belt_ratio.parquet";
pub const FLEET_MIX: &str = "fleet_mix.parquet";
/// Weights after a scenario's `[harm.weights]` changes (harm stage).
pub(crate) const HARM_CASE_WEIGHTS: &str = "harm_case_weights.parquet";
/// Every case as the harm stage sums it (weights, harm vector, P(death | MAIS)).
pub(crate) const HARM_CASES: &str = "harm_cases.parquet";

// ---- uncertainty stage ----
/// Every harm, validation, dose-response, fleet-mix and scenario-change figure with its
/// survey-design replicate SE and interval (long).
pub const UNCERTAINTY: &str = "uncertainty.parquet";
/// How the replicates were drawn: method, count, seed, level, clusters and strata.
pub const UNCERTAINTY_JSON: &str = "uncertainty.json";
/// Each scenario's change table with its paired interval (wide).
pub const SCENARIO_INTERVALS: &str = "scenario_intervals.parquet";

// ---- commands that add to a run ----
/// Harm totals on other speed grids (`fsm converge`).
pub(crate) const CONVERGENCE: &str = "convergence.parquet";
/// The approximating functions against the surrogate on the grid's own pulses
/// (`fsm approx-check`).
pub(crate) const APPROX_CHECK: &str = "approx_check.parquet";
/// Leave-one-year-out fits of the field calibration, each judged on its held-out year
/// (`fsm loyo`).
pub(crate) const LOYO: &str = "loyo.parquet";
/// The chest risk-curve sets judged in and out of sample (`fsm curves`).
pub(crate) const CURVE_SETS: &str = "curve_sets.parquet";
/// The data dictionary as CSV (`fsm export`).
pub(crate) const DICTIONARY_CSV: &str = "dictionary.csv";
/// The harm-minimising stiffness search (`fsm optimise`): its grid, path and optimum, the
/// optimum's change table against the baseline, its figure, and the folder of evaluated designs
/// (one sub-folder per point, `optimise/ltv_stiffness=0.850000/`).
pub const OPTIMISE: &str = "optimise.parquet";
pub const OPTIMISE_CHANGE: &str = "optimise_change.parquet";
pub const OPTIMISE_FIGURE: &str = "figures/optimise.svg";
pub(crate) const OPTIMISE_DIR: &str = "optimise";

// ---- scenarios ----
/// Folder of scenario outputs inside a run's output folder, one sub-folder per scenario.
pub(crate) const SCENARIOS_DIR: &str = "scenarios";
/// Where a weights-only scenario moves occupants, by MAIS level.
pub(crate) const SHIFT: &str = "shift.parquet";
/// A scenario's change against its reference (Table 2 layout, long).
pub(crate) const CHANGE: &str = "change.parquet";
/// What a scenario is and what it re-ran ([`ScenarioInfo`]).
pub(crate) const SCENARIO: &str = "scenario.json";

// ---- the run as a whole ----
pub const REPORT_HTML: &str = "report.html";
pub const REPORT_MD: &str = "report.md";
/// The verdicts and headline figures for CI.
pub(crate) const SUMMARY_JSON: &str = "summary.json";
/// The what-if page (written by the what-if stage).
pub(crate) const WHATIF_HTML: &str = "whatif.html";
/// What the run was: settings, inputs, each stage's outputs with their hashes.
pub(crate) const MANIFEST: &str = "manifest.json";
/// The stage cache kept between runs (fingerprints of inputs and settings).
pub(crate) const STATE: &str = ".fsm-state.json";

/// `scenario.json`, written by the scenario runner beside a scenario's tables.
#[derive(Debug, Clone, Deserialize, Serialize, Default)]
pub(crate) struct ScenarioInfo {
    pub(crate) name: String,
    #[serde(default)]
    pub(crate) description: String,
    #[serde(default)]
    pub(crate) file: String,
    /// Whether vehicle → occupant → injury were re-run (a vehicle, occupant or injury change).
    #[serde(default)]
    pub(crate) resimulated: bool,
    /// Whether the statistics side (ingest, stats) was re-run.
    #[serde(default)]
    pub(crate) reweighted_field: bool,
}
