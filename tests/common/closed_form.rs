//! Test problems with closed-form solutions, each beside its solution: the tests of the crash
//! simulation, the pulse features and HIC run the code on these and compare with the formulas
//! here. Accelerations are in g and positive as deceleration, times in s, speeds in m/s.

use std::f64::consts::PI;

use fsm::vehicle::G0;

/// One mass on one elastic, compression-only spring against a rigid barrier: contact lasts half
/// a period, a(t) = v0·ω·sin(ωt) with ω = √(k/m) until t = π/ω, then the mass rebounds freely
/// at −v0; the largest crush is v0/ω.
pub struct SpringMassBarrier {
    pub mass_kg: f64,
    pub stiffness_kn_per_m: f64,
    pub v0_mps: f64,
}

impl SpringMassBarrier {
    /// The problem as a vehicle model file: one mass, one linear spring that unloads on its
    /// loading line (so no energy is dissipated).
    pub fn model_toml(&self) -> String {
        format!(
            r#"
name = "sdof"
subject = "m"
[[mass]]
name = "m"
kg = {m:?}
[[spring]]
name = "k"
rear = "m"
front = "barrier"
curve = [[0.0, 0.0], [1.0, {k:?}]]
unload_kn_per_m = {k:?}
"#,
            m = self.mass_kg,
            k = self.stiffness_kn_per_m
        )
    }

    /// ω = √(k/m), rad/s.
    pub fn omega(&self) -> f64 {
        (self.stiffness_kn_per_m * 1e3 / self.mass_kg).sqrt()
    }

    /// End of contact, π/ω.
    pub fn contact_end_s(&self) -> f64 {
        PI / self.omega()
    }

    /// Peak deceleration v0·ω, g.
    pub fn peak_g(&self) -> f64 {
        self.v0_mps * self.omega() / G0
    }

    /// Deceleration at `t`, g.
    pub fn accel_g(&self, t: f64) -> f64 {
        if t <= self.contact_end_s() {
            self.peak_g() * (self.omega() * t).sin()
        } else {
            0.0
        }
    }

    /// Velocity after contact (elastic rebound), m/s.
    pub fn rebound_mps(&self) -> f64 {
        -self.v0_mps
    }

    /// Largest crush v0/ω, m.
    pub fn max_crush_m(&self) -> f64 {
        self.v0_mps / self.omega()
    }
}

/// Two masses meeting head-on at a closing speed V: momentum conservation puts each one's
/// velocity change up to the common velocity at V·m_other/(m_self + m_other).
pub fn common_velocity_delta_v_mps(closing_mps: f64, m_self: f64, m_other: f64) -> f64 {
    closing_mps * m_other / (m_self + m_other)
}

/// A half-sine pulse a(t) = A·sin(πt/T) on [0, T], zero after.
pub struct HalfSine {
    pub amp_g: f64,
    pub dur_s: f64,
}

impl HalfSine {
    /// Deceleration at `t`, g.
    pub fn accel_g(&self, t: f64) -> f64 {
        if t <= self.dur_s {
            self.amp_g * (PI * t / self.dur_s).sin()
        } else {
            0.0
        }
    }

    /// Velocity change ∫a dt = 2AT/π, m/s.
    pub fn delta_v_mps(&self) -> f64 {
        2.0 * self.amp_g * G0 * self.dur_s / PI
    }

    /// Time of the peak, T/2.
    pub fn t_peak_s(&self) -> f64 {
        self.dur_s / 2.0
    }

    /// Travel until rest when the pulse starts at its delta-V (at rest at T, no rebound):
    /// A·T²/π, m.
    pub fn travel_to_rest_m(&self) -> f64 {
        self.amp_g * G0 * self.dur_s * self.dur_s / PI
    }

    /// HIC with windows up to `w_max_s`: a window of width w centred on the peak gives
    /// HIC(w) = w^-1.5 (2AT/π)^2.5 sin^2.5(πw/2T); the free optimum solves tan x = 5x/3 with
    /// x = πw/2T, and a shorter HIC window than that optimum is the window itself.
    pub fn hic(&self, w_max_s: f64) -> f64 {
        let (amp, dur) = (self.amp_g, self.dur_s);
        let w = (2.0 * dur * hic_optimum_x() / PI).min(w_max_s);
        w.powf(-1.5) * (2.0 * amp * dur / PI).powf(2.5) * (PI * w / (2.0 * dur)).sin().powf(2.5)
    }
}

/// The root of tan x = 5x/3 in (0.5, 1.5), by bisection.
fn hic_optimum_x() -> f64 {
    let (mut lo, mut hi) = (0.5f64, 1.5f64);
    for _ in 0..200 {
        let m = 0.5 * (lo + hi);
        if m.tan() < 5.0 * m / 3.0 {
            lo = m
        } else {
            hi = m
        }
    }
    0.5 * (lo + hi)
}

/// HIC of a constant level A lasting at least the window W: A^2.5·W.
pub fn constant_pulse_hic(level_g: f64, window_s: f64) -> f64 {
    level_g.powf(2.5) * window_s
}
