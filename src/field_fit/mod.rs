//! Field-fitted quantities: the parts of the model estimated from field injury data rather than
//! from physics or published risk curves. Each is fitted on the fit years only (`[validation]
//! fit_years`) by `fsm calibrate`, stored in a table under `pipelines/tables/` with the fit
//! years and the hashes of the files it read, and applied unchanged by every run — a run on
//! other accident years re-estimates its case weights and field tables but never refits these,
//! which is what lets new years test the model.
//!
//! The table holds P(death | MAIS, delta-V band) ([`death`]) and the injuries of the body
//! regions the model does not simulate ([`regions`]).

pub(crate) mod death;
pub mod regions;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

use crate::years::Years;
pub(crate) use death::DeathTable;
pub(crate) use regions::OtherRegions;

/// The embedded table (the default of `[harm] field_calibration`).
pub(crate) const EMBEDDED: &str = include_str!("../../pipelines/tables/field_calibration.toml");
pub(crate) const EMBEDDED_PATH: &str = "pipelines/tables/field_calibration.toml";

/// A cell, probability or band of a calibration table that cannot be right.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InvalidTable(pub String);

/// Errors reading, checking or writing the calibration table.
#[derive(Debug, thiserror::Error)]
pub enum FieldFitError {
    #[error("{path}: {message}")]
    Table { path: String, message: String },
    #[error("{path}: {source}")]
    Toml {
        path: String,
        #[source]
        source: toml::de::Error,
    },
    #[error("{path}: {source}")]
    Invalid {
        path: String,
        #[source]
        source: InvalidTable,
    },
    /// A fitted table that fails its own checks.
    #[error(transparent)]
    Fit(#[from] InvalidTable),
    #[error("occupants: {0}")]
    Occupants(#[source] crate::table::TableError),
    #[error("occupants: {0}")]
    Validation(#[source] crate::stats::dose::InvalidValidation),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// One input file of a fit and its content hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputFile {
    pub file: String,
    pub sha256: String,
}

/// The calibration table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldCalibration {
    /// The tool and build that wrote it.
    pub fitted_by: String,
    /// Accident years of the fit.
    pub fit_years: Years,
    /// The raw tables read, by file name, with their SHA-256.
    pub input: Vec<InputFile>,
    pub death: DeathTable,
    /// The unsimulated regions' term; absent, MAIS comes from the simulated regions alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other_regions: Option<OtherRegions>,
    /// The severity of the crashes without a field delta-V; absent, they are distributed like
    /// the crashes with one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unknown_delta_v: Option<UnknownDeltaV>,
}

/// Crashes whose delta-V CDS did not reconstruct (neither GV.DVTOTAL nor a GV.DVEST band: a
/// yielding object, a sideswipe, too little data) carry about half the serious-injury share of
/// those it did. The stats stage gives their share of each fit group the group's delta-V PDF
/// on a scale `scale` times as severe; `scale` is fitted so that the model's MAIS 3+ share of
/// all occupants equals the field's on the fit years (with the other field-fitted terms).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnknownDeltaV {
    /// Severity of the crashes without a delta-V relative to those with one (1 = alike).
    pub scale: f64,
    /// The fit years' field MAIS 3+ share of all occupants, the target.
    pub field_share: f64,
    /// The model's share with the fitted scale, and with the scale 1 (and the term as fitted at
    /// scale 1: the model without this part of the table).
    pub(crate) model_share: f64,
    pub(crate) model_share_unscaled: f64,
    /// Weighted share of the fit years' rows without a delta-V, and their field MAIS 3+ share
    /// against that of the rows with one (the evidence the scale stands for).
    pub unknown_share: f64,
    pub unknown_mais3plus: f64,
    pub known_mais3plus: f64,
    /// Unweighted rows of the fit years.
    pub rows: usize,
}

/// The fit years' evidence for the scale: the weighted share of rows without a delta-V
/// (neither GV.DVTOTAL nor a DVEST band), and the MAIS 3+ share (MAIS 0–6 known) of the rows
/// without and with one. `occupants` has the ingest schema.
pub(crate) fn unknown_delta_v_evidence(
    occupants: &polars::prelude::DataFrame,
) -> polars::prelude::PolarsResult<(f64, f64, f64)> {
    use polars::prelude::*;
    let unknown = col("delta_v_kph")
        .is_null()
        .and(col("dv_est_band").is_null());
    let known_mais = col("mais").is_not_null().and(col("mais").lt_eq(lit(6)));
    let serious = col("mais").gt_eq(lit(3)).cast(DataType::Float64);
    let w = col("ratwgt");
    let s = occupants
        .clone()
        .lazy()
        .select([
            (w.clone() * unknown.clone().cast(DataType::Float64))
                .sum()
                .alias("w_unknown"),
            w.clone().sum().alias("w_all"),
            (w.clone() * serious.clone())
                .filter(known_mais.clone().and(unknown.clone()))
                .sum()
                .alias("s_unknown"),
            w.clone()
                .filter(known_mais.clone().and(unknown.clone()))
                .sum()
                .alias("m_unknown"),
            (w.clone() * serious)
                .filter(known_mais.clone().and(unknown.clone().not()))
                .sum()
                .alias("s_known"),
            w.filter(known_mais.and(unknown.not()))
                .sum()
                .alias("m_known"),
        ])
        .collect()?;
    let g = |c: &str| -> PolarsResult<f64> {
        Ok(s.column(c)?
            .cast(&DataType::Float64)?
            .f64()?
            .get(0)
            .unwrap_or(0.0))
    };
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
    Ok((
        ratio(g("w_unknown")?, g("w_all")?),
        ratio(g("s_unknown")?, g("m_unknown")?),
        ratio(g("s_known")?, g("m_known")?),
    ))
}

/// Range of the fitted scale: a crash without a delta-V is taken as between a fifth and twice
/// as severe as one with it; a fit at either end says the assumption does not hold.
pub(crate) const UNKNOWN_DELTA_V_SCALE_RANGE: [f64; 2] = [0.2, 2.0];

impl FieldCalibration {
    pub fn embedded() -> Self {
        // Written by `fsm calibrate`; checked by a unit test.
        Self::parse(EMBEDDED, EMBEDDED_PATH)
            .unwrap_or_else(|e| panic!("embedded {EMBEDDED_PATH} is invalid: {e}"))
    }

    pub fn load_or_embedded(path: Option<&Path>) -> Result<Self, FieldFitError> {
        match path {
            None => Ok(Self::embedded()),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| FieldFitError::Io {
                    path: p.to_path_buf(),
                    source,
                })?;
                Self::parse(&text, &p.display().to_string())
            }
        }
    }

    pub(crate) fn parse(text: &str, path: &str) -> Result<Self, FieldFitError> {
        let t: FieldCalibration = toml::from_str(text).map_err(|source| FieldFitError::Toml {
            path: path.into(),
            source,
        })?;
        let invalid = |source| FieldFitError::Invalid {
            path: path.into(),
            source,
        };
        let bad = |message| FieldFitError::Table {
            path: path.into(),
            message,
        };
        t.death.check().map_err(invalid)?;
        if let Some(r) = &t.other_regions {
            r.check().map_err(invalid)?;
            if r.delta_v_bands_kph != t.death.delta_v_bands_kph {
                return Err(bad(format!(
                    "other_regions bands {:?} differ from the death table's {:?}",
                    r.delta_v_bands_kph, t.death.delta_v_bands_kph
                )));
            }
        }
        if let Some(u) = &t.unknown_delta_v {
            let [lo, hi] = UNKNOWN_DELTA_V_SCALE_RANGE;
            if !(u.scale >= lo && u.scale <= hi) {
                return Err(bad(format!(
                    "unknown_delta_v.scale = {} is outside [{lo}, {hi}]",
                    u.scale
                )));
            }
        }
        Ok(t)
    }

    /// The table as TOML with a header saying what it is.
    pub(crate) fn to_toml(&self) -> Result<String, FieldFitError> {
        let body = toml::to_string(self).map_err(|e| FieldFitError::Table {
            path: "field calibration".into(),
            message: e.to_string(),
        })?;
        Ok(format!(
            "# Field-fitted quantities of the fleet systems model, written by `fsm calibrate`\n\
             # (do not edit by hand: rerun it). Fitted on the accident years `fit_years` only, from\n\
             # the files listed under [[input]] (SHA-256); every run applies this table unchanged,\n\
             # whatever its own years (src/field_fit).\n\
             #\n\
             # [death]: P(death | MAIS, delta-V band) — the design-weighted share of occupants who died\n\
             # of the crash (OA.DEATH 1-95; 96 ruled disease and 99 unknown left out) among those of\n\
             # that MAIS in that GV.DVTOTAL band; a cell with fewer than `min_rows` rows takes its\n\
             # MAIS level's share over every band (`pooled = true`). `se` is the design-based SE\n\
             # (the run's [validation] design), `rows` and `deaths` the unweighted counts.\n\
             #\n\
             # [other_regions]: injuries of the body regions the model does not simulate — q, the\n\
             # probability of a serious (AIS 3+) injury to one of them by delta-V band and belt, and\n\
             # `given_serious`, P(AIS >= 4, 5, 6 | AIS 3+) of those injuries, over all bands and (in\n\
             # [[other_regions.severity]]) by band; combined with the simulated regions as one more\n\
             # independent region. Fitted from a run of the physics alone on the fit years: q makes\n\
             # each cell's MAIS 3+ share the field's (0 where the physics already reaches it; cells\n\
             # under `min_rows` field rows take their band's value with belts pooled); `field_share`\n\
             # and `physics_share` are that cell's before the term. A band's level shares make its\n\
             # MAIS 4+, 5+, 6+ shares the field's; a level with fewer than `min_events` field rows in\n\
             # the band takes the all-band value (`pooled`). [[other_regions.minor]]: p, the\n\
             # probability of a minor (AIS 1) injury to an unsimulated region by crash mode, fitted\n\
             # last so that each mode's MAIS 1+ share of all occupants is the field's (`model_share`\n\
             # is the model's before it, 0 where the model already reaches the field).\n\
             #\n\
             # [unknown_delta_v]: the crashes without a field delta-V (no DVTOTAL, no DVEST band) get\n\
             # their fit group's delta-V PDF on a scale `scale` times as severe, fitted so that the\n\
             # model's MAIS 3+ share of all occupants is the field's on the fit years.\n\n{body}"
        ))
    }

    /// How a sample's years stand to the fit: `in_sample`, `out_of_sample` or `mixed`.
    pub(crate) fn relation(&self, years: &Years) -> &'static str {
        let fit = self.fit_years.as_slice();
        let inside = years.as_slice().iter().filter(|y| fit.contains(y)).count();
        if inside == years.len() {
            "in_sample"
        } else if inside == 0 {
            "out_of_sample"
        } else {
            "mixed"
        }
    }
}

/// Columns of `field_terms.parquet`, in order.
pub const FIELD_TERMS_COLUMNS: [&str; 10] = [
    "quantity",
    "band",
    "belt",
    "mode",
    "mais",
    "value",
    "se",
    "field_rows",
    "pooled",
    "fit_years",
];

impl FieldCalibration {
    /// Every parameter of the table as rows (`field_terms.parquet`): P(death | MAIS, band)
    /// (`death`), and, when `with_regions` and the table has them, the unsimulated regions'
    /// P(serious injury | band, belt) (`other_regions_q`) and P(AIS ≥ k | serious)
    /// (`other_regions_given_serious`, k in `mais`) and P(minor injury | crash mode)
    /// (`other_regions_minor`); when `with_unknown_delta_v`, the severity
    /// scale of the crashes without a delta-V (`unknown_delta_v_scale`).
    pub(crate) fn parameters(
        &self,
        with_regions: bool,
        with_unknown_delta_v: bool,
    ) -> polars::prelude::PolarsResult<polars::prelude::DataFrame> {
        let mut quantity: Vec<&str> = Vec::new();
        let mut band: Vec<Option<String>> = Vec::new();
        let mut belt: Vec<Option<String>> = Vec::new();
        let mut mode: Vec<Option<String>> = Vec::new();
        let mut mais: Vec<Option<i32>> = Vec::new();
        let mut value: Vec<f64> = Vec::new();
        let mut se: Vec<Option<f64>> = Vec::new();
        let mut rows: Vec<Option<i64>> = Vec::new();
        let mut pooled: Vec<Option<bool>> = Vec::new();
        for c in &self.death.cell {
            quantity.push("death");
            band.push(Some(c.band.clone()));
            belt.push(None);
            mode.push(None);
            mais.push(Some(i32::from(c.mais)));
            value.push(c.p);
            se.push(c.se);
            rows.push(Some(c.rows as i64));
            pooled.push(Some(c.pooled));
        }
        if let (true, Some(r)) = (with_regions, &self.other_regions) {
            for c in &r.cell {
                quantity.push("other_regions_q");
                band.push(Some(c.band.clone()));
                belt.push(Some(c.belt.clone()));
                mode.push(None);
                mais.push(Some(3));
                value.push(c.q);
                se.push(None);
                rows.push(Some(c.field_rows as i64));
                pooled.push(Some(c.pooled));
            }
            for (i, v) in r.given_serious.iter().enumerate() {
                quantity.push("other_regions_given_serious");
                band.push(None);
                belt.push(None);
                mode.push(None);
                mais.push(Some(4 + i as i32));
                value.push(*v);
                se.push(None);
                rows.push(None);
                pooled.push(None);
            }
            for sv in &r.severity {
                for (i, v) in sv.given_serious.iter().enumerate() {
                    quantity.push("other_regions_given_serious");
                    band.push(Some(sv.band.clone()));
                    belt.push(None);
                    mode.push(None);
                    mais.push(Some(4 + i as i32));
                    value.push(*v);
                    se.push(None);
                    rows.push(Some(sv.field_events[i] as i64));
                    pooled.push(Some(sv.pooled[i]));
                }
            }
        }
        if let (true, Some(r)) = (with_regions, &self.other_regions) {
            for m in &r.minor {
                quantity.push("other_regions_minor");
                band.push(None);
                belt.push(None);
                mode.push(Some(m.mode.clone()));
                mais.push(Some(1));
                value.push(m.p);
                se.push(None);
                rows.push(Some(m.field_rows as i64));
                pooled.push(None);
            }
        }
        if let (true, Some(u)) = (with_unknown_delta_v, &self.unknown_delta_v) {
            quantity.push("unknown_delta_v_scale");
            band.push(None);
            belt.push(None);
            mode.push(None);
            mais.push(Some(3));
            value.push(u.scale);
            se.push(None);
            rows.push(Some(u.rows as i64));
            pooled.push(None);
        }
        let n = quantity.len();
        polars::prelude::df! {
            "quantity" => quantity,
            "band" => band,
            "belt" => belt,
            "mode" => mode,
            "mais" => mais,
            "value" => value,
            "se" => se,
            "field_rows" => rows,
            "pooled" => pooled,
            "fit_years" => vec![self.fit_years.to_string(); n],
        }
    }
}

/// Fit every field-fitted quantity on the in-scope occupants of the fit years (`occupants`,
/// the ingest schema) and record the raw files read.
pub(crate) fn fit(
    occupants: &polars::prelude::DataFrame,
    fit_years: &Years,
    raw_files: &[PathBuf],
    validation: &crate::stats::ValidationSettings,
    dvest: &crate::stats::fit::DvBands,
) -> Result<FieldCalibration, FieldFitError> {
    let table = |message: String| FieldFitError::Table {
        path: "occupants".into(),
        message,
    };
    validation.validate().map_err(FieldFitError::Validation)?;
    // the run's design (strata or none), so the death table's SEs are the field tables' own
    let occ = crate::stats::input::Occupants::from_frame_with(occupants, validation.design())
        .map_err(FieldFitError::Occupants)?;
    if let Some(y) = occ
        .rows
        .iter()
        .map(|o| o.year)
        .find(|y| !fit_years.as_slice().contains(y))
    {
        return Err(table(format!(
            "has rows of {y}, outside the fit years {fit_years}: a fit sees the fit years only"
        )));
    }
    let mut input = Vec::new();
    for f in raw_files {
        input.push(InputFile {
            file: f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            sha256: sha256_file(f)?,
        });
    }
    Ok(FieldCalibration {
        fitted_by: format!(
            "{} {} (build {})",
            env!("CARGO_PKG_NAME"),
            env!("CARGO_PKG_VERSION"),
            env!("FSM_BUILD_ID")
        ),
        fit_years: fit_years.clone(),
        input,
        death: death::fit(&occ, dvest, validation, death::DEFAULT_MIN_ROWS),
        other_regions: None,
        unknown_delta_v: None,
    })
}

/// SHA-256 of a file, hex.
pub(crate) fn sha256_file(path: &Path) -> Result<String, FieldFitError> {
    let bytes = std::fs::read(path).map_err(|source| FieldFitError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_table_parses_and_round_trips() {
        let t = FieldCalibration::embedded();
        let back = FieldCalibration::parse(&t.to_toml().unwrap(), "x").unwrap();
        assert_eq!(back, t);
        assert!(!t.input.is_empty());
        let fit = t.fit_years.clone();
        assert_eq!(t.relation(&fit), "in_sample");
        assert_eq!(t.relation(&"2030".parse().unwrap()), "out_of_sample");
    }

    #[test]
    fn a_severity_scale_outside_its_range_is_refused() {
        let mut t = FieldCalibration::embedded();
        let u = t
            .unknown_delta_v
            .as_mut()
            .expect("the shipped table has the scale");
        u.scale = 2.5;
        let err = FieldCalibration::parse(&t.to_toml().unwrap(), "cal.toml").unwrap_err();
        assert!(
            err.to_string().contains("cal.toml")
                && err.to_string().contains("unknown_delta_v.scale = 2.5"),
            "{err}"
        );
        // and the fit years' evidence is what it says: fewer serious injuries without a delta-V
        let u = FieldCalibration::embedded().unknown_delta_v.unwrap();
        assert!(u.unknown_mais3plus < u.known_mais3plus);
        assert!(u.scale < 1.0 && u.model_share_unscaled > u.field_share);
    }
}
