//! `[harm]` settings: the weight adjustments a scenario makes to the case weights, the fleet-mix
//! sweep, and the scenario pipeline files a run also evaluates.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use super::HarmError;

/// `[harm]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct HarmSettings {
    /// Changes to the case weights before Harm is summed (none by default).
    pub weights: WeightSettings,
    /// The LTV fleet-share sweep (the paper's figure 11).
    pub fleet_mix: FleetMixSettings,
    /// Scenario pipeline files (relative to this pipeline file) evaluated after the baseline;
    /// each says `base = "<this file>"` and overrides what it changes.
    pub(crate) scenarios: Vec<PathBuf>,
    /// Table of field-fitted quantities (`fsm calibrate`); default: the embedded
    /// `pipelines/tables/field_calibration.toml`.
    pub(crate) field_calibration: Option<PathBuf>,
    /// MAIS from the simulated body regions alone: the field calibration's other-regions term
    /// (`[other_regions]`) is not combined in (the fit of that term runs this way).
    pub(crate) simulated_regions_only: bool,
}

/// `[harm.weights]`: replace one factor of the case weights by a rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct WeightSettings {
    /// Belt use: P(belted | every other case variable) set to this rate.
    pub belt_rate: Option<f64>,
    /// Air bag availability: P(available | every other case variable) set to this rate.
    pub airbag_rate: Option<f64>,
    /// LTV share of the fleet, by the fleet-mix odds rule (see [`crate::harm::fleet_mix`]).
    pub(crate) ltv_share: Option<f64>,
}

/// `[harm.fleet_mix]`: the sweep over LTV fleet shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FleetMixSettings {
    /// LTV shares of the fleet to evaluate (0 = all cars, 1 = all LTVs); empty turns the sweep off.
    pub ltv_shares: Vec<f64>,
    /// The baseline environment's LTV fleet share, the reference of the odds rule. Default: the
    /// case-weighted LTV share of subject vehicles in the baseline case weights.
    pub(crate) baseline_ltv_share: Option<f64>,
}

impl Default for FleetMixSettings {
    fn default() -> Self {
        FleetMixSettings {
            // The paper's figure 11: 0% to 100% LTVs in 10% steps.
            ltv_shares: (0..=10).map(|i| i as f64 / 10.0).collect(),
            baseline_ltv_share: None,
        }
    }
}

fn check_rate(name: &str, v: Option<f64>) -> Result<(), HarmError> {
    match v {
        Some(x) if !(0.0..=1.0).contains(&x) => Err(HarmError::Settings(format!(
            "`{name}` = {x} is not a rate in [0, 1]"
        ))),
        _ => Ok(()),
    }
}

impl HarmSettings {
    /// Rates must be rates; the baseline share must lie strictly inside (0, 1).
    pub(crate) fn validate(&self) -> Result<(), HarmError> {
        check_rate("weights.belt_rate", self.weights.belt_rate)?;
        check_rate("weights.airbag_rate", self.weights.airbag_rate)?;
        check_rate("weights.ltv_share", self.weights.ltv_share)?;
        for &s in &self.fleet_mix.ltv_shares {
            check_rate("fleet_mix.ltv_shares", Some(s))?;
        }
        if let Some(s0) = self.fleet_mix.baseline_ltv_share {
            if !(s0 > 0.0 && s0 < 1.0) {
                return Err(HarmError::Settings(format!(
                    "`fleet_mix.baseline_ltv_share` = {s0} must lie strictly between 0 and 1"
                )));
            }
        }
        Ok(())
    }

    /// The settings the harm stage's outputs depend on (the scenario list does not change them).
    pub(crate) fn stage_fingerprint(
        &self,
    ) -> (&WeightSettings, &FleetMixSettings, &Option<PathBuf>, bool) {
        (
            &self.weights,
            &self.fleet_mix,
            &self.field_calibration,
            self.simulated_regions_only,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_outside_unit_interval_are_rejected() {
        let mut s = HarmSettings::default();
        assert!(s.validate().is_ok());
        s.weights.belt_rate = Some(1.2);
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("belt_rate") && e.contains("1.2"), "{e}");
        s.weights.belt_rate = None;
        s.fleet_mix.baseline_ltv_share = Some(1.0);
        assert!(s.validate().is_err());
    }
}
