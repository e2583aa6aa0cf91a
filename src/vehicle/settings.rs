//! The `[vehicle]` section of a pipeline file.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use super::simulate::SimOptions;
use super::VehicleError;

/// `[vehicle]` settings: which models, which speeds, and how to integrate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleSettings {
    /// Car model file, relative to the pipeline file (the embedded copy is used when the
    /// default path does not exist).
    pub car_model: PathBuf,
    /// LTV model file, as `car_model`.
    pub ltv_model: PathBuf,
    /// Rigid-barrier impact speeds, km/h, one per speed index.
    pub barrier_speeds_kph: Vec<f64>,
    /// Head-on impact speed of each vehicle, km/h (closing speed is twice this).
    pub headon_speeds_kph: Vec<f64>,
    /// Factor on every spring force of the car model (1 = as calibrated).
    pub car_stiffness: f64,
    /// Factor on every spring force of the LTV model (0.85 = the paper's −15 % LTV).
    pub ltv_stiffness: f64,
    /// Integrator time step, s.
    pub step_s: f64,
    /// Sampling interval of the written pulses, s (10 kHz, as crash-test data acquisition).
    pub output_step_s: f64,
    /// Length of every pulse record, s.
    pub end_time_s: f64,
    /// Channel frequency class of the compartment-pulse filter (SAE J211: CFC 60).
    pub cfc: f64,
    /// Barrier speed of figure 12 (car and LTV barrier pulses), km/h.
    pub figure_barrier_kph: f64,
    /// Per-vehicle speed of the car–LTV head-on figure, km/h.
    pub figure_headon_kph: f64,
    /// LTV stiffness factor of the modified case in the head-on figure.
    pub figure_ltv_stiffness: f64,
    /// Share the stage's simulations between run folders through the content-addressed cache
    /// (`pipeline::run_vehicle`, as the occupant stage's); it changes no output, so it is not
    /// part of the fingerprint.
    pub cache: bool,
}

/// The default impact speeds of both modes (head-on: per vehicle), km/h.
pub(crate) const DEFAULT_SPEEDS_KPH: [f64; 10] =
    [8.0, 16.0, 24.0, 32.0, 40.0, 48.0, 56.0, 64.0, 72.0, 80.0];

impl Default for VehicleSettings {
    fn default() -> Self {
        VehicleSettings {
            car_model: PathBuf::from("vehicles/car.toml"),
            ltv_model: PathBuf::from("vehicles/ltv.toml"),
            // Every 8 km/h from 8 to 80: the field's delta-V mass lies mostly below 30 km/h, so
            // the grid starts low enough that no case stands for crashes of half its severity
            // (the paper's 24-80 km/h put 87 % of the weight on the 24 km/h case).
            barrier_speeds_kph: DEFAULT_SPEEDS_KPH.to_vec(),
            headon_speeds_kph: DEFAULT_SPEEDS_KPH.to_vec(),
            car_stiffness: 1.0,
            ltv_stiffness: 1.0,
            step_s: 1.0e-5,
            output_step_s: 1.0e-4,
            end_time_s: 0.2,
            cfc: 60.0,
            figure_barrier_kph: 56.0,
            figure_headon_kph: 58.0,
            figure_ltv_stiffness: 0.85,
            cache: true,
        }
    }
}

impl VehicleSettings {
    /// Integrator options from these settings.
    pub fn sim_options(&self) -> SimOptions {
        SimOptions {
            step_s: self.step_s,
            output_step_s: self.output_step_s,
            end_time_s: self.end_time_s,
        }
    }

    /// Check the settings against the grid's number of speeds.
    pub(crate) fn validate(&self, n_speeds: usize) -> Result<(), VehicleError> {
        let bad = |m: String| Err(VehicleError::Settings(m));
        for (key, list) in [
            ("barrier_speeds_kph", &self.barrier_speeds_kph),
            ("headon_speeds_kph", &self.headon_speeds_kph),
        ] {
            if list.len() != n_speeds {
                return bad(format!(
                    "`{key}` has {} speeds but [grid] n_speeds = {n_speeds}",
                    list.len()
                ));
            }
            if let Some(s) = list.iter().find(|s| {
                !(s.is_finite() && **s > 0.0 && super::simulate::SPEED_RANGE_KPH.contains(*s))
            }) {
                return bad(format!(
                    "`{key}` has speed {s} km/h: speeds must be positive and at most {} km/h",
                    super::simulate::SPEED_RANGE_KPH.end()
                ));
            }
        }
        for (key, v) in [
            ("car_stiffness", self.car_stiffness),
            ("ltv_stiffness", self.ltv_stiffness),
            ("figure_ltv_stiffness", self.figure_ltv_stiffness),
            ("cfc", self.cfc),
            ("figure_barrier_kph", self.figure_barrier_kph),
            ("figure_headon_kph", self.figure_headon_kph),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("`{key}` = {v} must be positive"));
            }
        }
        for (key, v) in [
            ("figure_barrier_kph", self.figure_barrier_kph),
            ("figure_headon_kph", self.figure_headon_kph),
        ] {
            super::simulate::check_speed_kph(&format!("`{key}` ="), v)
                .map_err(VehicleError::SpeedSetting)?;
        }
        self.sim_options()
            .validate()
            .map(|_| ())
            .map_err(VehicleError::Options)
    }
}
