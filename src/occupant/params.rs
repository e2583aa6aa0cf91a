//! Parameters of the occupant surrogate, read from `pipelines/tables/occupant_surrogate.toml`
//! (embedded; a pipeline may point at another file). Their basis is noted in the file.

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::OccupantError;
use crate::domain::{Seat, Size};
use crate::injury::ClipKind;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Integration {
    pub step_s: f64,
    pub(crate) output_step_s: f64,
    pub(crate) after_pulse_s: f64,
    pub(crate) max_duration_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PerSize {
    pub(crate) f05: f64,
    pub(crate) m50: f64,
    pub(crate) m95: f64,
}

impl PerSize {
    pub(crate) fn get(&self, s: Size) -> f64 {
        match s {
            Size::F05 => self.f05,
            Size::M50 => self.m50,
            Size::M95 => self.m95,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Chest {
    pub(crate) stiffness: PerSize,
    pub(crate) max_deflection_m: PerSize,
    pub(crate) belt_share: f64,
    pub(crate) bag_share: f64,
    /// Share of the wheel hub's or instrument panel's load on the sternum.
    pub(crate) structure_share: f64,
    pub(crate) clip: ClipKind,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Neck {
    pub(crate) stiffness: f64,
    pub(crate) travel_m: f64,
    pub(crate) stop_stiffness: f64,
    pub(crate) damping: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Belt {
    pub(crate) slack_m: f64,
    pub(crate) stiffness: f64,
    pub(crate) lap_slack_m: f64,
    pub(crate) lap_stiffness: f64,
    pub(crate) damping: f64,
    /// Webbing tightening over which the damping builds up to its full value (m).
    pub(crate) damping_depth_m: f64,
    /// 0 = no load limiter.
    pub(crate) load_limit_n: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Spine {
    /// Resistance to forward pitch of the torso over the pelvis (hip flexion), N/m of chest travel.
    pub(crate) flexion_stiffness: f64,
    /// Forward torso travel over the pelvis before the stiff stop (0: the old linear spine).
    pub(crate) flexion_travel_m: f64,
    /// Beyond the flexion travel, and backwards.
    pub(crate) stiffness: f64,
    pub(crate) damping: f64,
    /// Coulomb friction coefficient of the seat cushion on the pelvis.
    pub(crate) seat_friction: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Airbag {
    pub(crate) free_travel_m: f64,
    pub(crate) lead_s: f64,
    pub(crate) min_fire_s: f64,
    pub(crate) inflate_s: f64,
    /// No deployment in a crash whose compartment velocity change is below this, km/h.
    pub(crate) threshold_kph: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Knee {
    pub(crate) gap_m: f64,
    pub(crate) stiffness: f64,
    pub(crate) plateau_n: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SeatGeometry {
    pub(crate) torso_gap_m: f64,
    pub(crate) torso_stiffness: f64,
    pub(crate) torso_plateau_n: f64,
    /// Stroke of the collapsing column or crushing panel before it bottoms out.
    pub(crate) torso_stroke_m: f64,
    pub(crate) head_gap_m: f64,
    pub(crate) head_stiffness: f64,
    pub(crate) head_plateau_n: f64,
    pub(crate) bag_torso_gap_m: f64,
    pub(crate) bag_torso_stiffness: f64,
    pub(crate) bag_torso_plateau_n: f64,
    pub(crate) bag_head_gap_m: f64,
    pub(crate) bag_head_stiffness: f64,
    pub(crate) bag_head_plateau_n: f64,
    /// Thickness of a deployed air bag left between the occupant and the wheel or panel when
    /// it bottoms out: with the bag, the hard contacts engage this much later.
    pub(crate) bag_residual_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Seats {
    pub(crate) driver: SeatGeometry,
    pub(crate) right_front: SeatGeometry,
}

/// The whole parameter file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurrogateParams {
    pub integration: Integration,
    pub(crate) chest: Chest,
    pub(crate) neck: Neck,
    pub(crate) belt: Belt,
    pub(crate) spine: Spine,
    pub(crate) airbag: Airbag,
    pub(crate) knee: Knee,
    pub(crate) seat: Seats,
    pub(crate) size_gap_scale: PerSize,
    /// Pre-crash braking of the field's crashes: the training runs (and the calibration's
    /// every-speed ordering checks, which stand for the field) start where it leaves the
    /// occupant; the NCAP and FMVSS 208 point checks, barrier tests, have none. Absent: every
    /// run starts at rest in the seat.
    #[serde(default)]
    pub(crate) precrash: Option<Precrash>,
}

pub(crate) const EMBEDDED: &str = include_str!("../../pipelines/tables/occupant_surrogate.toml");
pub(crate) const EMBEDDED_PATH: &str = "pipelines/tables/occupant_surrogate.toml";

impl SurrogateParams {
    pub fn embedded() -> Self {
        // Checked by a unit test: the shipped table is valid.
        Self::parse(EMBEDDED, EMBEDDED_PATH).expect("embedded occupant_surrogate.toml is valid")
    }

    pub(crate) fn load_or_embedded(path: Option<&Path>) -> Result<Self, OccupantError> {
        match path {
            None => Ok(Self::embedded()),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| OccupantError::Io {
                    path: p.to_path_buf(),
                    source,
                })?;
                Self::parse(&text, &p.display().to_string())
            }
        }
    }

    pub(crate) fn parse(text: &str, path: &str) -> Result<Self, OccupantError> {
        let p: SurrogateParams = toml::from_str(text).map_err(|e| OccupantError::Table {
            path: path.to_string(),
            message: e.to_string(),
        })?;
        let i = &p.integration;
        let bad = |m: &str| {
            Err(OccupantError::Table {
                path: path.to_string(),
                message: m.to_string(),
            })
        };
        if !(i.step_s > 0.0 && i.output_step_s >= i.step_s && i.max_duration_s > 0.0) {
            return bad("integration: need 0 < step_s <= output_step_s and max_duration_s > 0");
        }
        let c = &p.chest;
        if ![c.belt_share, c.bag_share, c.structure_share]
            .iter()
            .all(|s| (0.0..=1.0).contains(s))
        {
            return bad("chest.belt_share, bag_share and structure_share must lie in [0, 1]");
        }
        let positive = [
            p.chest.stiffness.f05,
            p.chest.stiffness.m50,
            p.chest.stiffness.m95,
            p.belt.stiffness,
            p.belt.lap_stiffness,
            p.spine.stiffness,
            p.spine.flexion_stiffness,
            p.neck.stiffness,
            p.neck.stop_stiffness,
            p.knee.stiffness,
        ];
        if positive.iter().any(|x| x.is_nan() || *x <= 0.0) {
            return bad("stiffnesses must be positive");
        }
        if let Some(b) = &p.precrash {
            if !((0.0..=1.5).contains(&b.decel_g) && (0.0..=3.0).contains(&b.duration_s)) {
                return bad("precrash: decel_g must lie in [0, 1.5] and duration_s in [0, 3]");
            }
        }
        if !(p.spine.flexion_travel_m >= 0.0 && (0.0..=1.5).contains(&p.spine.seat_friction)) {
            return bad("spine.flexion_travel_m must be >= 0 and spine.seat_friction in [0, 1.5]");
        }
        if !(p.belt.damping >= 0.0 && p.belt.damping_depth_m >= 0.0) {
            return bad("belt.damping and belt.damping_depth_m must be >= 0");
        }
        Ok(p)
    }

    pub(crate) fn seat(&self, seat: Seat) -> &SeatGeometry {
        match seat {
            Seat::Driver => &self.seat.driver,
            Seat::RightFront => &self.seat.right_front,
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn embedded_parameters_parse() {
        let p = super::SurrogateParams::embedded();
        assert!(p.integration.step_s > 0.0);
    }
}

/// Pre-crash braking before the impact: a constant compartment deceleration for a while, the
/// air bag not fired, from which the crash starts with the occupant where braking left it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Precrash {
    pub(crate) decel_g: f64,
    pub(crate) duration_s: f64,
}
