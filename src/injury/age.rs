//! Chest tolerance by age: the representative age of each age band and the linear 50 % risk
//! deflection D50(age) of Kent et al. (2003), from `pipelines/tables/age_tolerance.toml`. A
//! chest metric of an occupant of age a enters the (cadaver-based) curves as
//! metric · D50(reference age) / D50(a).

use serde::{Deserialize, Serialize};

use super::InjuryError;
use crate::domain::{AgeBand, Label};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BandAge {
    pub(crate) band: AgeBand,
    pub(crate) age: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct AgeTolerance {
    /// The age the chest curves stand for (their subjects').
    pub(crate) reference_age: f64,
    /// 50 % risk chest deflection (share of chest depth) at 30 and at 70 years.
    pub(crate) d50_at_30: f64,
    pub(crate) d50_at_70: f64,
    pub(crate) band: Vec<BandAge>,
}

const EMBEDDED: &str = include_str!("../../pipelines/tables/age_tolerance.toml");
pub(crate) const EMBEDDED_PATH: &str = "pipelines/tables/age_tolerance.toml";

impl super::DataTable for AgeTolerance {
    const EMBEDDED: &'static str = EMBEDDED;
    const EMBEDDED_PATH: &'static str = EMBEDDED_PATH;

    fn parse(text: &str, path: &str) -> Result<Self, InjuryError> {
        let t: AgeTolerance = toml::from_str(text).map_err(|e| InjuryError::table(path, e))?;
        for b in AgeBand::ALL {
            let n = t.band.iter().filter(|r| r.band == *b).count();
            if n != 1 {
                return Err(InjuryError::invalid(
                    path,
                    format!("needs exactly one row for age band `{b}`, found {n}"),
                ));
            }
        }
        let ages_ok = t
            .band
            .iter()
            .all(|b| b.age.is_finite() && (0.0..=120.0).contains(&b.age));
        // D50 must stay positive over the ages used
        let positive = t
            .band
            .iter()
            .map(|b| b.age)
            .chain([t.reference_age])
            .all(|a| t.d50(a) > 0.0);
        if !(ages_ok && positive && t.reference_age.is_finite() && t.d50_at_30 > t.d50_at_70) {
            return Err(InjuryError::invalid(
                path,
                "ages must lie in 0-120, D50 must fall with age and stay positive",
            ));
        }
        Ok(t)
    }
}

impl AgeTolerance {
    /// D50 at age `a`: linear through the two published points.
    pub(crate) fn d50(&self, a: f64) -> f64 {
        self.d50_at_30 + (a - 30.0) * (self.d50_at_70 - self.d50_at_30) / 40.0
    }

    /// The representative age of a band.
    pub(crate) fn age(&self, band: AgeBand) -> f64 {
        self.band
            .iter()
            .find(|b| b.band == band)
            .map(|b| b.age)
            .expect("parse guarantees one row per band")
    }

    /// The factor on a chest metric of an occupant of `band`.
    pub(crate) fn chest_factor(&self, band: AgeBand) -> f64 {
        self.d50(self.reference_age) / self.d50(self.age(band))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::injury::DataTable;

    #[test]
    fn younger_chests_tolerate_more() {
        let t = AgeTolerance::embedded();
        // Kent's two points, and the linear law between them
        assert!((t.d50(30.0) - 0.43).abs() < 1e-12 && (t.d50(70.0) - 0.33).abs() < 1e-12);
        assert!((t.d50(50.0) - 0.38).abs() < 1e-12);
        // 22 years: D50 = 0.45, against 0.355 at the reference 60
        let young = t.chest_factor(AgeBand::Young);
        assert!((young - 0.355 / 0.45).abs() < 1e-12, "{young}");
        assert!(young < t.chest_factor(AgeBand::Middle));
        assert!(t.chest_factor(AgeBand::Older) > 1.0);
    }
}
