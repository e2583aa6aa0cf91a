//! Combined Thoracic Index, CTI = A_max / A_int + D_max / D_int (Kleinberger et al. 1998), with
//! A_max the 3 ms chest acceleration (g), D_max the sternal deflection (mm) and per-dummy
//! intercepts read from `pipelines/tables/cti_intercepts.toml` (embedded; overridable).

use serde::{Deserialize, Serialize};

use super::InjuryError;
use crate::domain::{Label, Size};

/// One dummy's CTI intercepts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CtiIntercept {
    pub(crate) size: Size,
    pub(crate) a_int_g: f64,
    pub(crate) d_int_mm: f64,
    pub(crate) tag: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CtiTable {
    pub(crate) dummy: Vec<CtiIntercept>,
}

const EMBEDDED: &str = include_str!("../../pipelines/tables/cti_intercepts.toml");
pub(crate) const EMBEDDED_PATH: &str = "pipelines/tables/cti_intercepts.toml";

impl super::DataTable for CtiTable {
    const EMBEDDED: &'static str = EMBEDDED;
    const EMBEDDED_PATH: &'static str = EMBEDDED_PATH;

    fn parse(text: &str, path: &str) -> Result<Self, InjuryError> {
        let t: CtiTable = toml::from_str(text).map_err(|e| InjuryError::table(path, e))?;
        for s in Size::ALL {
            let rows: Vec<&CtiIntercept> = t.dummy.iter().filter(|d| d.size == *s).collect();
            if rows.len() != 1 {
                return Err(InjuryError::invalid(
                    path,
                    format!("needs exactly one row for size `{s}`, found {}", rows.len()),
                ));
            }
            let d = rows[0];
            if !(d.a_int_g > 0.0 && d.d_int_mm > 0.0) {
                return Err(InjuryError::invalid(
                    path,
                    format!("size `{s}`: a_int_g and d_int_mm must be positive"),
                ));
            }
        }
        Ok(t)
    }
}

impl CtiTable {
    pub(crate) fn get(&self, size: Size) -> &CtiIntercept {
        self.dummy
            .iter()
            .find(|d| d.size == size)
            .expect("parse guarantees one row per size")
    }

    /// CTI of a 3 ms chest acceleration (g) and a chest deflection (mm).
    pub(crate) fn cti(&self, size: Size, chest_g: f64, chest_d_mm: f64) -> f64 {
        let d = self.get(size);
        chest_g / d.a_int_g + chest_d_mm / d.d_int_mm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::injury::DataTable;

    #[test]
    fn embedded_intercepts_and_the_index() {
        let t = CtiTable::embedded();
        // at the intercepts of the 50th male each term is 1
        assert!((t.cti(Size::M50, 85.0, 102.0) - 2.0).abs() < 1e-12);
        assert!((t.cti(Size::F05, 73.0, 0.0) - 1.0).abs() < 1e-12);
        let bad = "[[dummy]]\nsize=\"f05\"\na_int_g=1.0\nd_int_mm=1.0\ntag=\"x\"\n";
        let e = CtiTable::parse(bad, "c.toml").unwrap_err().to_string();
        assert!(e.contains("c.toml") && e.contains("m50"), "{e}");
    }
}
