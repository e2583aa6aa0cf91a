//! Harm weights per AIS level (a fatality = 1), read from `pipelines/tables/harm_weights.toml`
//! (embedded; overridable): they score a head or chest AIS probability vector.

use serde::{Deserialize, Serialize};

use super::risk::AIS_LEVELS;
use super::InjuryError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct HarmWeights {
    pub(crate) name: String,
    pub(crate) tag: String,
    pub(crate) weights: Vec<f64>,
}

const EMBEDDED: &str = include_str!("../../pipelines/tables/harm_weights.toml");
pub(crate) const EMBEDDED_PATH: &str = "pipelines/tables/harm_weights.toml";

impl super::DataTable for HarmWeights {
    const EMBEDDED: &'static str = EMBEDDED;
    const EMBEDDED_PATH: &'static str = EMBEDDED_PATH;

    fn parse(text: &str, path: &str) -> Result<Self, InjuryError> {
        let w: HarmWeights = toml::from_str(text).map_err(|e| InjuryError::table(path, e))?;
        if w.weights.len() != AIS_LEVELS {
            return Err(InjuryError::invalid(
                path,
                format!(
                    "weights needs {AIS_LEVELS} values (AIS 0..6), got {}",
                    w.weights.len()
                ),
            ));
        }
        if w.weights.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err(InjuryError::invalid(
                path,
                "weights must be finite and non-negative",
            ));
        }
        if w.weights.windows(2).any(|p| p[1] < p[0]) {
            return Err(InjuryError::invalid(
                path,
                "weights must not decrease with AIS level",
            ));
        }
        Ok(w)
    }
}

impl HarmWeights {
    /// Σ w_n p_n of an AIS probability vector.
    pub(crate) fn score(&self, p: &[f64; AIS_LEVELS]) -> f64 {
        self.weights.iter().zip(p).map(|(w, p)| w * p).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::injury::DataTable;

    #[test]
    fn embedded_weights_score_a_certain_fatality_as_one() {
        let w = HarmWeights::embedded();
        let mut p = [0.0; AIS_LEVELS];
        p[6] = 1.0;
        assert_eq!(w.score(&p), 1.0);
        p = [0.0; AIS_LEVELS];
        p[3] = 0.5;
        p[0] = 0.5;
        assert!((w.score(&p) - 0.02875).abs() < 1e-12);
        let e = HarmWeights::parse("name=\"x\"\ntag=\"x\"\nweights=[0.0, 1.0]\n", "w.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("w.toml") && e.contains("7 values"), "{e}");
        assert!(HarmWeights::parse(
            "name=\"x\"\ntag=\"x\"\nweights=[0.0, 1.0, 0.5, 1, 1, 1, 1]\n",
            "w.toml"
        )
        .is_err());
    }
}
