//! The knee–thigh–hip region: the femur load of one leg scaled to the mid-size male's tolerance
//! by the size's hip-fracture force (`pipelines/tables/kth_tolerance.toml`), the metric of the
//! femur-load risk curves.

use serde::{Deserialize, Serialize};

use super::InjuryError;
use crate::domain::{Label, Size};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct KthSize {
    pub(crate) size: Size,
    /// Femur load at 50 % risk of hip fracture, kN.
    pub(crate) f50_kn: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct KthTolerance {
    pub(crate) size: Vec<KthSize>,
}

const EMBEDDED: &str = include_str!("../../pipelines/tables/kth_tolerance.toml");
pub(crate) const EMBEDDED_PATH: &str = "pipelines/tables/kth_tolerance.toml";

impl super::DataTable for KthTolerance {
    const EMBEDDED: &'static str = EMBEDDED;
    const EMBEDDED_PATH: &'static str = EMBEDDED_PATH;

    fn parse(text: &str, path: &str) -> Result<Self, InjuryError> {
        let t: KthTolerance = toml::from_str(text).map_err(|e| InjuryError::table(path, e))?;
        for s in Size::ALL {
            let n = t.size.iter().filter(|r| r.size == *s).count();
            if n != 1 {
                return Err(InjuryError::invalid(
                    path,
                    format!("needs exactly one row for size `{s}`, found {n}"),
                ));
            }
        }
        if let Some(r) = t
            .size
            .iter()
            .find(|r| !(r.f50_kn.is_finite() && r.f50_kn > 0.0))
        {
            return Err(InjuryError::invalid(
                path,
                format!("size `{}`: f50_kn must be positive", r.size),
            ));
        }
        Ok(t)
    }
}

impl KthTolerance {
    fn f50(&self, size: Size) -> f64 {
        self.size
            .iter()
            .find(|r| r.size == size)
            .map(|r| r.f50_kn)
            .expect("parse guarantees one row per size")
    }

    /// The femur load of `size` on the mid-size male's scale, kN.
    pub(crate) fn metric(&self, size: Size, femur_kn: f64) -> f64 {
        femur_kn * self.f50(Size::M50) / self.f50(size)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::injury::DataTable;

    #[test]
    fn sizes_scale_to_the_mid_size_male() {
        let t = KthTolerance::embedded();
        assert_eq!(t.metric(Size::M50, 5.0), 5.0);
        // a small female's 4.46 kN is the mid-size male's 6.00 kN
        assert!((t.metric(Size::F05, 4.46) - 6.0).abs() < 1e-12);
        assert!(t.metric(Size::M95, 6.0) < 6.0);
        assert!(KthTolerance::parse("[[size]]\nsize = \"m50\"\nf50_kn = 6.0\n", "k.toml").is_err());
    }
}
