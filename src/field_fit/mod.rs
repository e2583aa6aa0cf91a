//! Field-fitted quantities: the parts of the model estimated from field injury data rather than
//! from physics or published risk curves. Each is fitted on the fit years only (`[validation]
//! fit_years`) by `fsm calibrate`, stored in a table under `pipelines/tables/` with the fit
//! years and the hashes of the files it read, and applied unchanged by every run — a run on
//! other accident years re-estimates its case weights and field tables but never refits these,
//! which is what lets new years test the model.
//!
//! The table holds P(death | MAIS, delta-V band) ([`death`]) and the injuries of the body
//! regions the model does not simulate ([`regions`]).

pub mod death;
pub mod regions;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

use crate::years::Years;
pub use death::{DeathCell, DeathTable};
pub use regions::OtherRegions;

/// The embedded table (the default of `[harm] field_calibration`).
pub const EMBEDDED: &str = include_str!("../../pipelines/tables/field_calibration.toml");
pub const EMBEDDED_PATH: &str = "pipelines/tables/field_calibration.toml";

/// Errors reading, checking or writing the calibration table.
#[derive(Debug, thiserror::Error)]
pub enum FieldFitError {
    #[error("{path}: {message}")]
    Table { path: String, message: String },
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
}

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

    pub fn parse(text: &str, path: &str) -> Result<Self, FieldFitError> {
        let t: FieldCalibration = toml::from_str(text).map_err(|e| FieldFitError::Table {
            path: path.into(),
            message: e.to_string(),
        })?;
        let bad = |message| FieldFitError::Table {
            path: path.into(),
            message,
        };
        t.death.check().map_err(bad)?;
        if let Some(r) = &t.other_regions {
            r.check().map_err(bad)?;
            if r.delta_v_bands_kph != t.death.delta_v_bands_kph {
                return Err(bad(format!(
                    "other_regions bands {:?} differ from the death table's {:?}",
                    r.delta_v_bands_kph, t.death.delta_v_bands_kph
                )));
            }
        }
        Ok(t)
    }

    /// The table as TOML with a header saying what it is.
    pub fn to_toml(&self) -> Result<String, FieldFitError> {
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
             # ((year, PSU) clusters), `rows` and `deaths` the unweighted counts.\n\
             #\n\
             # [other_regions]: injuries of the body regions the model does not simulate — q, the\n\
             # probability of a serious (AIS 3+) injury to one of them by delta-V band and belt, and\n\
             # `given_serious`, P(AIS >= 4, 5, 6 | AIS 3+) of those injuries; combined with the\n\
             # simulated regions as one more independent region. Fitted from a run of the physics\n\
             # alone on the fit years: q makes each cell's MAIS 3+ share the field's (0 where the\n\
             # physics already reaches it; cells under `min_rows` field rows take their band's value\n\
             # with belts pooled); `field_share` and `physics_share` are that cell's before the term.\n\n{body}"
        ))
    }

    /// How a sample's years stand to the fit: `in_sample`, `out_of_sample` or `mixed`.
    pub fn relation(&self, years: &Years) -> &'static str {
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
pub const FIELD_TERMS_COLUMNS: [&str; 9] = [
    "quantity",
    "band",
    "belt",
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
    /// (`other_regions_given_serious`, k in `mais`).
    pub fn parameters(
        &self,
        with_regions: bool,
    ) -> polars::prelude::PolarsResult<polars::prelude::DataFrame> {
        let mut quantity: Vec<&str> = Vec::new();
        let mut band: Vec<Option<String>> = Vec::new();
        let mut belt: Vec<Option<String>> = Vec::new();
        let mut mais: Vec<Option<i32>> = Vec::new();
        let mut value: Vec<f64> = Vec::new();
        let mut se: Vec<Option<f64>> = Vec::new();
        let mut rows: Vec<Option<i64>> = Vec::new();
        let mut pooled: Vec<Option<bool>> = Vec::new();
        for c in &self.death.cell {
            quantity.push("death");
            band.push(Some(c.band.clone()));
            belt.push(None);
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
                mais.push(Some(4 + i as i32));
                value.push(*v);
                se.push(None);
                rows.push(None);
                pooled.push(None);
            }
        }
        let n = quantity.len();
        polars::prelude::df! {
            "quantity" => quantity,
            "band" => band,
            "belt" => belt,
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
pub fn fit(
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
    validation.validate().map_err(table)?;
    let occ =
        crate::stats::input::Occupants::from_frame(occupants).map_err(|e| table(e.to_string()))?;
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
    })
}

/// SHA-256 of a file, hex.
pub fn sha256_file(path: &Path) -> Result<String, FieldFitError> {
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
}
