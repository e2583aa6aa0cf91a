//! `[uncertainty]`: how many survey-design replicates, their seed and the interval's level.

use serde::{Deserialize, Serialize};

/// `[uncertainty]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UncertaintySettings {
    /// Rao–Wu bootstrap replicates; 0 (the default) turns the stage off (`fsm run --replicates N`
    /// overrides). Off by default because a replicate costs about 0.3 s (docs/uncertainty.md):
    /// 200 would add a minute to a run that otherwise takes seconds.
    pub replicates: usize,
    /// Seed of the replicates' draws: the same seed gives the same replicates.
    pub seed: u64,
    /// Level of the percentile intervals.
    pub confidence: f64,
}

impl Default for UncertaintySettings {
    fn default() -> Self {
        UncertaintySettings {
            replicates: 0,
            seed: 20_050_101,
            confidence: 0.95,
        }
    }
}

impl UncertaintySettings {
    pub(crate) fn validate(&self) -> Result<(), String> {
        if !(self.confidence > 0.5 && self.confidence < 1.0) {
            return Err(format!(
                "confidence = {} must lie strictly between 0.5 and 1",
                self.confidence
            ));
        }
        if self.replicates == 1 {
            return Err("replicates = 1 gives no spread: use 0 (off) or at least 2".into());
        }
        Ok(())
    }
}
