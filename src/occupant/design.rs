//! The designed training pulses of the approximating functions: around the simulated subject
//! pulses, each vehicle class is re-simulated with its springs scaled by several stiffness
//! factors, into the rigid barrier and head-on into every partner class (unscaled), over a
//! speed range wider than the grid's, so the fits interpolate rather than extrapolate.

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

use super::surrogate::CompartmentPulse;
use super::OccupantError;
use crate::domain::{CrashKey, Mode, Partner, VehicleClass};
use crate::vehicle::{self, VehicleSettings};

/// `[occupant.design]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DesignSettings {
    /// Factors on every spring of the subject vehicle's model.
    pub stiffness_factors: Vec<f64>,
    /// Rigid-barrier speeds, km/h.
    pub barrier_speeds_kph: Vec<f64>,
    /// Head-on speed of each vehicle, km/h.
    pub headon_speeds_kph: Vec<f64>,
}

impl Default for DesignSettings {
    fn default() -> Self {
        DesignSettings {
            stiffness_factors: vec![0.8, 1.0, 1.25],
            // From 8 km/h, so the lowest simulated cases are inside the training range.
            barrier_speeds_kph: vec![
                8.0, 16.0, 24.0, 32.0, 40.0, 48.0, 56.0, 64.0, 72.0, 80.0, 88.0,
            ],
            headon_speeds_kph: vec![8.0, 16.0, 24.0, 32.0, 40.0, 48.0, 58.0, 68.0, 78.0, 84.0],
        }
    }
}

/// One designed pulse of a subject vehicle class.
#[derive(Debug, Clone)]
pub struct TrainingPulse {
    pub(crate) vehicle: VehicleClass,
    pub(crate) features: [f64; 5],
    pub(crate) pulse: CompartmentPulse,
}

/// The five features of the vehicle stage, in the approximating functions' order.
pub(crate) fn feature_vector(f: &vehicle::PulseFeatures) -> [f64; 5] {
    [
        f.delta_v_kph,
        f.peak_g,
        f.t_peak_ms,
        f.peak_disp_m,
        f.t_peak_disp_ms,
    ]
}

#[derive(Debug, Clone, Copy)]
enum Job {
    Barrier(VehicleClass, f64, f64),
    HeadOn(VehicleClass, VehicleClass, f64, f64),
}

/// Simulate the designed pulses of every class in `classes`.
pub(crate) fn design_pulses(
    design: &DesignSettings,
    vs: &VehicleSettings,
    classes: &[VehicleClass],
    base_dir: &Path,
    progress: &ProgressBar,
) -> Result<Vec<TrainingPulse>, OccupantError> {
    let mut models = std::collections::HashMap::new();
    for &c in classes {
        models.insert(c, vehicle::sweep::load_model(vs, c, base_dir)?);
    }
    let mut jobs = Vec::new();
    for &v in classes {
        for &f in &design.stiffness_factors {
            jobs.extend(
                design
                    .barrier_speeds_kph
                    .iter()
                    .map(|&s| Job::Barrier(v, f, s)),
            );
            for &p in classes {
                jobs.extend(
                    design
                        .headon_speeds_kph
                        .iter()
                        .map(|&s| Job::HeadOn(v, p, f, s)),
                );
            }
        }
    }
    progress.set_length(jobs.len() as u64);
    progress.set_position(0);
    progress.set_message("designed training pulses");
    let opts = vs.sim_options();
    jobs.par_iter()
        .map(|job| {
            let (v, _description, run, speed, closing, partner) = match *job {
                Job::Barrier(v, f, s) => {
                    let m = models[&v].scaled(f)?;
                    let run = vehicle::simulate_barrier(&m, s, &opts)?;
                    (
                        v,
                        format!("{v} x{f} barrier {s} km/h"),
                        run,
                        s,
                        s,
                        Partner::None,
                    )
                }
                Job::HeadOn(v, p, f, s) => {
                    let m = models[&v].scaled(f)?;
                    let run = vehicle::simulate_headon(&m, &models[&p], s, s, &opts)?;
                    let desc = format!("{v} x{f} head-on {p} {s}+{s} km/h");
                    (v, desc, run, s, 2.0 * s, Partner::from(p))
                }
            };
            let key = CrashKey {
                mode: if partner == Partner::None {
                    Mode::Single
                } else {
                    Mode::HeadOn
                },
                vehicle: v,
                partner,
                speed_index: 0,
            };
            let subject = vehicle::sweep::subject(&run, 0, key, speed, closing)?;
            progress.inc(1);
            Ok(TrainingPulse {
                vehicle: v,
                features: feature_vector(&subject.features),
                pulse: CompartmentPulse::from_subject(&subject),
            })
        })
        .collect()
}
