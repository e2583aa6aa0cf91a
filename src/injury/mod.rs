//! Injury stage: HIC15/HIC36 ([`hic`]), chest 3 ms clips ([`chest`]), CTI ([`cti`]), injury
//! risk curves to AIS probability vectors ([`risk`]), harm weights ([`harm_weights`]) and the
//! stage that turns every case's occupant response into its harm vector ([`vectors`]); the
//! signal files of `fsm metrics` ([`signal_file`]).
//!
//! Every constant (curve parameters, CTI intercepts, weights) is read from a data table under
//! `pipelines/tables/` with its provenance; the tables are embedded and a pipeline may point at
//! its own copies.

pub(crate) mod age;
pub(crate) mod chest;
pub(crate) mod cti;
pub(crate) mod figures;
pub(crate) mod harm_weights;
pub mod hic;
pub(crate) mod kth;
pub mod risk;
pub(crate) mod signal;
pub(crate) mod signal_file;
pub(crate) mod vectors;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use chest::{clip, clip_continuous, clip_cumulative, ClipKind, CLIP_WINDOW_S};
pub(crate) use cti::CtiTable;
pub(crate) use harm_weights::HarmWeights;
pub use hic::{hic, hic_reference, hic_short_long, Hic};
pub use risk::{CurveSet, Metric, RiskCurveFile, AIS_LEVELS};
pub use signal::{Signal, SignalError};
pub(crate) use signal_file::{SignalFile, SignalFileError};
pub use vectors::{combine_max, run, HarmModel};

/// HIC windows (49 CFR 571.208 S6.2).
pub const HIC15_WINDOW_S: f64 = 0.015;
pub const HIC36_WINDOW_S: f64 = 0.036;

/// Which HIC the head risk curves take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub(crate) enum HicMetric {
    Hic15,
    /// The Prasad/Mertz and NHTSA log-normal curves were built on HIC36-era data (default).
    #[default]
    Hic36,
}

/// How the body regions' AIS vectors make a case's MAIS distribution (its harm vector).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Combine {
    /// MAIS is the maximum over regions, the regions independent given the case:
    /// P(MAIS ≤ k) = Π_r P(AIS_r ≤ k) (default).
    #[default]
    IndependentMax,
    /// The paper's rule: the region whose vector scores the higher harm governs alone.
    Governing,
}

/// `[injury]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InjurySettings {
    /// Name of the HIC curve set in the risk-curve table.
    pub(crate) hic_curves: String,
    /// Name of the CTI curve set in the risk-curve table.
    pub(crate) cti_curves: String,
    /// Name of the femur-load (knee–thigh–hip) curve set in the risk-curve table.
    pub(crate) kth_curves: String,
    /// Which HIC the head curves take.
    pub(crate) hic_metric: HicMetric,
    /// How the regions' vectors combine into the case's MAIS distribution.
    pub(crate) combine: Combine,
    /// Scale the chest metric by the occupant's age band (Kent et al. 2003 tolerance, the
    /// age-tolerance table): the cadaver-based curves stand for old subjects.
    pub(crate) chest_age: bool,
    /// Risk-curve table (TOML); the embedded `pipelines/tables/risk_curves.toml` when absent.
    pub(crate) risk_curves: Option<PathBuf>,
    /// Harm-weight table (TOML); the embedded `pipelines/tables/harm_weights.toml` when absent.
    pub(crate) harm_weights: Option<PathBuf>,
    /// CTI intercept table (TOML); the embedded `pipelines/tables/cti_intercepts.toml` when absent.
    pub(crate) cti_intercepts: Option<PathBuf>,
    /// Knee–thigh–hip tolerance by size (TOML); the embedded `pipelines/tables/kth_tolerance.toml`.
    pub(crate) kth_tolerance: Option<PathBuf>,
    /// Chest tolerance by age (TOML); the embedded `pipelines/tables/age_tolerance.toml`.
    pub(crate) age_tolerance: Option<PathBuf>,
}

impl Default for InjurySettings {
    fn default() -> Self {
        InjurySettings {
            hic_curves: "prasad_mertz".into(),
            cti_curves: "kleinberger_logistic".into(),
            kth_curves: "kuppa_2001".into(),
            hic_metric: HicMetric::Hic36,
            combine: Combine::IndependentMax,
            chest_age: true,
            risk_curves: None,
            harm_weights: None,
            cti_intercepts: None,
            kth_tolerance: None,
            age_tolerance: None,
        }
    }
}

impl InjurySettings {
    /// The settings with relative table paths resolved against `base` (the pipeline's folder).
    pub(crate) fn resolved(&self, base: &Path) -> Self {
        let r = |p: &Option<PathBuf>| p.as_deref().map(|p| crate::layout::resolve_in(base, p));
        InjurySettings {
            risk_curves: r(&self.risk_curves),
            harm_weights: r(&self.harm_weights),
            cti_intercepts: r(&self.cti_intercepts),
            kth_tolerance: r(&self.kth_tolerance),
            age_tolerance: r(&self.age_tolerance),
            ..self.clone()
        }
    }

    /// Table files these settings read (for the stage's cache fingerprint).
    pub(crate) fn table_files(&self) -> Vec<PathBuf> {
        [
            &self.risk_curves,
            &self.harm_weights,
            &self.cti_intercepts,
            &self.kth_tolerance,
            &self.age_tolerance,
        ]
        .into_iter()
        .flatten()
        .cloned()
        .collect()
    }
}

/// Errors of the injury stage.
#[derive(Debug, thiserror::Error)]
pub enum InjuryError {
    #[error("{path}: {message}")]
    Table { path: String, message: String },
    #[error("{path}: {source}")]
    Toml {
        path: String,
        #[source]
        source: toml::de::Error,
    },
    #[error("{path}: curve set `{set}`: {source}")]
    CurveSet {
        path: String,
        set: String,
        #[source]
        source: risk::InvalidCurveSet,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("unknown risk-curve set `{name}`; sets for this metric: {known}")]
    UnknownCurveSet { name: String, known: String },
    #[error("risk-curve set `{name}` is not a {expected:?} curve set")]
    WrongMetric { name: String, expected: Metric },
    #[error("curve set `{set}`: metric value {value} is not a finite number ≥ 0")]
    BadMetric { set: String, value: f64 },
    #[error(transparent)]
    Column(#[from] crate::table::TableError),
    #[error("occupant_response row {row}: {message}")]
    Row { row: usize, message: String },
    #[error("building harm_vectors: {0}")]
    Polars(#[from] polars::prelude::PolarsError),
    #[error(transparent)]
    Chart(#[from] crate::chart::ChartError),
}

impl InjuryError {
    /// A data table that is not the TOML it should be.
    pub(crate) fn table(path: &str, source: toml::de::Error) -> Self {
        InjuryError::Toml {
            path: path.to_string(),
            source,
        }
    }
    pub(crate) fn invalid(path: &str, message: impl Into<String>) -> Self {
        InjuryError::Table {
            path: path.to_string(),
            message: message.into(),
        }
    }
}

/// A data table shipped with the tool (embedded) that a setting may replace by a file.
pub trait DataTable: Sized {
    const EMBEDDED: &'static str;
    const EMBEDDED_PATH: &'static str;
    fn parse(text: &str, path: &str) -> Result<Self, InjuryError>;

    fn embedded() -> Self {
        // Each shipped table is checked by a unit test of its module.
        Self::parse(Self::EMBEDDED, Self::EMBEDDED_PATH)
            .unwrap_or_else(|e| panic!("embedded {} is invalid: {e}", Self::EMBEDDED_PATH))
    }

    /// The embedded table, or the file at `path`.
    fn load_or_embedded(path: Option<&Path>) -> Result<Self, InjuryError> {
        match path {
            None => Ok(Self::embedded()),
            Some(p) => Self::parse(&read_table(p)?, &p.display().to_string()),
        }
    }
}

pub(crate) fn read_table(p: &Path) -> Result<String, InjuryError> {
    std::fs::read_to_string(p).map_err(|source| InjuryError::Io {
        path: p.to_path_buf(),
        source,
    })
}

/// Every metric `fsm metrics` reports for one resultant signal.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct SignalMetrics {
    pub(crate) hic15: Hic,
    pub(crate) hic36: Hic,
    pub(crate) clip3ms_continuous: f64,
    pub(crate) clip3ms_cumulative: f64,
    pub(crate) peak_g: f64,
}

/// HIC15, HIC36, both 3 ms clips and the peak of a resultant acceleration signal.
pub(crate) fn signal_metrics(t_s: &[f64], a_g: &[f64]) -> Result<SignalMetrics, SignalError> {
    let s = Signal::resultant(t_s, a_g)?;
    let (hic15, hic36) = hic_short_long(&s, HIC15_WINDOW_S, HIC36_WINDOW_S)?;
    Ok(SignalMetrics {
        hic15,
        hic36,
        clip3ms_continuous: clip_continuous(&s, CLIP_WINDOW_S)?,
        clip3ms_cumulative: clip_cumulative(&s, CLIP_WINDOW_S)?,
        peak_g: s.peak(),
    })
}
