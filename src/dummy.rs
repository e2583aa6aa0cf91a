//! The Hybrid III dummies that stand for the grid's occupant sizes, read from
//! `pipelines/tables/dummies.toml` (embedded; a pipeline may point at another file).

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::domain::{Label, Size};

/// One dummy's anthropometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Dummy {
    pub(crate) size: Size,
    pub(crate) name: String,
    pub(crate) stature_cm: f64,
    pub(crate) mass_kg: f64,
    pub(crate) sitting_height_mm: f64,
    pub(crate) head_kg: f64,
    pub(crate) upper_body_kg: f64,
}

/// The dummy table: one row per occupant size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DummyTable {
    pub(crate) dummy: Vec<Dummy>,
}

#[derive(Debug, thiserror::Error)]
pub enum DummyError {
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

const EMBEDDED: &str = include_str!("../pipelines/tables/dummies.toml");

impl DummyTable {
    /// The table shipped with the tool.
    pub fn embedded() -> Self {
        // The embedded file is part of the source tree and is checked by a unit test.
        Self::parse(EMBEDDED, "pipelines/tables/dummies.toml")
            .expect("embedded dummies.toml is valid")
    }

    pub(crate) fn load(path: &Path) -> Result<Self, DummyError> {
        let text = std::fs::read_to_string(path).map_err(|e| DummyError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    pub(crate) fn parse(text: &str, path: &str) -> Result<Self, DummyError> {
        let t: DummyTable = toml::from_str(text).map_err(|e| DummyError::Parse {
            path: path.to_string(),
            message: e.to_string(),
        })?;
        for s in Size::ALL {
            if t.dummy.iter().filter(|d| d.size == *s).count() != 1 {
                return Err(DummyError::Invalid {
                    path: path.to_string(),
                    message: format!("needs exactly one dummy of size `{s}`"),
                });
            }
        }
        if let Some(d) = t
            .dummy
            .iter()
            .find(|d| !(d.stature_cm > 0.0 && d.mass_kg > 0.0))
        {
            return Err(DummyError::Invalid {
                path: path.to_string(),
                message: format!("dummy `{}` needs a positive stature and mass", d.size),
            });
        }
        Ok(t)
    }

    pub(crate) fn get(&self, size: Size) -> &Dummy {
        // `parse` guarantees one dummy per size.
        self.dummy
            .iter()
            .find(|d| d.size == size)
            .expect("one dummy per size")
    }

    /// Sizes in order of stature with the stature bin edges between them (midpoints).
    pub(crate) fn stature_bins(&self) -> Vec<(Size, f64, f64)> {
        let mut d: Vec<&Dummy> = self.dummy.iter().collect();
        d.sort_by(|a, b| a.stature_cm.total_cmp(&b.stature_cm));
        (0..d.len())
            .map(|i| {
                let lo = if i == 0 {
                    f64::NEG_INFINITY
                } else {
                    0.5 * (d[i - 1].stature_cm + d[i].stature_cm)
                };
                let hi = if i + 1 == d.len() {
                    f64::INFINITY
                } else {
                    0.5 * (d[i].stature_cm + d[i + 1].stature_cm)
                };
                (d[i].size, lo, hi)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_table_gives_the_midpoint_bins() {
        let t = DummyTable::embedded();
        let bins = t.stature_bins();
        assert_eq!(bins[0].0, Size::F05);
        assert_eq!(bins[0].2, 163.0);
        assert_eq!(bins[1].2, 181.5);
        assert!(bins[2].2.is_infinite());
        assert!(DummyTable::parse("[[dummy]]\nsize = \"f05\"\nname=\"x\"\nstature_cm=1.0\nmass_kg=1.0\nsitting_height_mm=1.0\nhead_kg=1.0\nupper_body_kg=1.0\n", "x.toml").is_err());
    }
}
