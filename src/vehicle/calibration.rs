//! Calibration targets of the representative models (`pipelines/vehicles/calibration-targets.toml`)
//! and their evaluation: simulate each target's crash and read the quantity it constrains.

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::features::pulse_features_with_speed;
use super::model::VehicleModel;
use super::simulate::{simulate_barrier, simulate_headon, CrashRun, SimOptions};
use super::VehicleError;
use crate::domain::VehicleClass;

/// The embedded targets file.
pub(crate) const TARGETS_TOML: &str =
    include_str!("../../pipelines/vehicles/calibration-targets.toml");

/// A quantity a target constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    PeakG,
    TPeakMs,
    PeakDispM,
    DeltaVKph,
    /// First to last instant with barrier force, ms.
    DurationMs,
}

/// One calibration target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub label: String,
    /// The subject vehicle.
    pub vehicle: VehicleClass,
    /// The other vehicle of a head-on crash (absent: rigid barrier).
    #[serde(default)]
    pub partner: Option<VehicleClass>,
    /// Stiffness factor applied to the partner.
    #[serde(default = "one")]
    pub partner_stiffness: f64,
    /// Impact speed of each vehicle, km/h.
    pub speed_kph: f64,
    pub quantity: Quantity,
    pub min: f64,
    pub max: f64,
    pub nominal: f64,
    pub(crate) source: String,
    /// False for a target documented as not met together with the others.
    #[serde(default = "yes")]
    pub required: bool,
}

fn yes() -> bool {
    true
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetsFile {
    target: Vec<Target>,
}

/// A target with the value the models achieve.
#[derive(Debug, Clone)]
pub struct Achieved {
    pub target: Target,
    pub value: f64,
}

impl Achieved {
    pub fn met(&self) -> bool {
        self.value >= self.target.min && self.value <= self.target.max
    }
}

/// Parse a targets file.
pub(crate) fn targets_from_toml(text: &str, origin: &Path) -> Result<Vec<Target>, VehicleError> {
    let f: TargetsFile = toml::from_str(text).map_err(|e| VehicleError::Parse {
        path: origin.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(f.target)
}

/// The embedded targets.
pub fn embedded_targets() -> Result<Vec<Target>, VehicleError> {
    targets_from_toml(
        TARGETS_TOML,
        Path::new("<embedded vehicles/calibration-targets.toml>"),
    )
}

/// Simulate every target's crash with these models and read the constrained quantity.
pub fn evaluate(
    targets: &[Target],
    car: &VehicleModel,
    ltv: &VehicleModel,
    opts: &SimOptions,
) -> Result<Vec<Achieved>, VehicleError> {
    let pick = |c: VehicleClass| match c {
        VehicleClass::Car => car,
        VehicleClass::Ltv => ltv,
    };
    targets
        .iter()
        .map(|t| {
            let subject = pick(t.vehicle);
            let run = match t.partner {
                None => simulate_barrier(subject, t.speed_kph, opts)?,
                Some(p) => {
                    let partner = pick(p).scaled(t.partner_stiffness)?;
                    simulate_headon(subject, &partner, t.speed_kph, t.speed_kph, opts)?
                }
            };
            Ok(Achieved {
                target: t.clone(),
                value: quantity(&run, t.quantity)?,
            })
        })
        .collect()
}

/// A quantity of the first vehicle of a run.
pub fn quantity(run: &CrashRun, q: Quantity) -> Result<f64, VehicleError> {
    let v = &run.vehicles[0];
    let f = pulse_features_with_speed(&run.t_s, &v.accel_g, v.impact_speed_mps)?;
    Ok(match q {
        Quantity::PeakG => f.peak_g,
        Quantity::TPeakMs => f.t_peak_ms,
        Quantity::PeakDispM => f.peak_disp_m,
        Quantity::DeltaVKph => f.delta_v_kph,
        Quantity::DurationMs => {
            let loaded: Vec<f64> = run
                .t_s
                .iter()
                .zip(&run.contact_force_kn)
                .filter(|(_, f)| **f > 0.0)
                .map(|(t, _)| *t)
                .collect();
            match (loaded.first(), loaded.last()) {
                (Some(a), Some(b)) => (b - a) * 1000.0,
                _ => 0.0,
            }
        }
    })
}

/// The calibration table (Markdown) of target vs achieved.
pub fn markdown_table(rows: &[Achieved]) -> String {
    let mut s = String::from(
        "| target | source | range | aimed at | achieved | met |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let t = &r.target;
        s.push_str(&format!(
            "| {} | {} | {} – {} | {} | {:.3} | {} |\n",
            t.label,
            t.source,
            t.min,
            t.max,
            t.nominal,
            r.value,
            match (r.met(), t.required) {
                (true, _) => "yes",
                (false, true) => "**no**",
                (false, false) => "**no** (documented)",
            }
        ));
    }
    s
}
