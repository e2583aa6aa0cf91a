//! The five crash-pulse features of the occupant approximating functions (paper section 4),
//! read from a compartment pulse after SAE J211 CFC 60 filtering.
//!
//! Sign convention: acceleration in g, deceleration positive (a vehicle moving forward and
//! slowing down has a positive pulse). Times are on the pulse's own clock (t = 0 at first
//! contact for simulated pulses).

use serde::{Deserialize, Serialize};

use super::filter::cfc_filter;
use super::{VehicleError, G0};

/// The channel class applied before features are read (SAE J211/1, vehicle structure
/// accelerations for integration and occupant-compartment pulses).
pub(crate) const FEATURE_CFC: f64 = 60.0;

/// Features of one compartment pulse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PulseFeatures {
    /// Velocity change including rebound: the largest cumulative ∫a dt, km/h.
    pub delta_v_kph: f64,
    /// Peak of the CFC 60 deceleration, g.
    pub peak_g: f64,
    /// Time of that peak, ms.
    pub t_peak_ms: f64,
    /// Peak (dynamic) forward displacement of the compartment: its travel until it first comes
    /// to rest (for a barrier test, the dynamic crush), or its largest travel if it never does, m.
    pub peak_disp_m: f64,
    /// Time of the peak displacement, ms.
    pub t_peak_disp_ms: f64,
    /// Peak of the unfiltered deceleration, g.
    pub peak_g_raw: f64,
}

/// Features of a pulse whose initial speed is not known: displacement is taken in the frame in
/// which the compartment ends at rest (initial speed = the delta-V). For a barrier-type pulse
/// without rebound this is the ground frame; use [`pulse_features_with_speed`] when the impact
/// speed is known.
pub fn pulse_features(t_s: &[f64], accel_g: &[f64]) -> Result<PulseFeatures, VehicleError> {
    features(t_s, accel_g, None)
}

/// Features of a pulse of a compartment that was moving at `v0_mps` when the pulse began;
/// displacement is in the ground frame (for a barrier test, the dynamic crush).
pub fn pulse_features_with_speed(
    t_s: &[f64],
    accel_g: &[f64],
    v0_mps: f64,
) -> Result<PulseFeatures, VehicleError> {
    if !v0_mps.is_finite() {
        return Err(VehicleError::Pulse(format!(
            "initial speed {v0_mps} is not finite"
        )));
    }
    features(t_s, accel_g, Some(v0_mps))
}

/// The sample interval of a uniformly sampled record.
pub(crate) fn uniform_step(t_s: &[f64]) -> Result<f64, VehicleError> {
    let bad = |m: String| Err(VehicleError::Pulse(m));
    if t_s.len() < 3 {
        return bad(format!("{} samples; need at least 3", t_s.len()));
    }
    let dt = (t_s[t_s.len() - 1] - t_s[0]) / (t_s.len() - 1) as f64;
    if !(dt.is_finite() && dt > 0.0) {
        return bad("times must increase".into());
    }
    for (i, w) in t_s.windows(2).enumerate() {
        if !((w[1] - w[0]) - dt).abs().le(&(1e-6 * dt)) {
            return bad(format!(
                "sample {} at t = {} s: interval {} s differs from the mean {dt} s; \
                 the J211 filter needs uniform sampling",
                i + 2,
                w[1],
                w[1] - w[0]
            ));
        }
    }
    Ok(dt)
}

fn features(t_s: &[f64], accel_g: &[f64], v0: Option<f64>) -> Result<PulseFeatures, VehicleError> {
    if t_s.len() != accel_g.len() {
        return Err(VehicleError::Pulse(format!(
            "{} times but {} accelerations",
            t_s.len(),
            accel_g.len()
        )));
    }
    let dt = uniform_step(t_s)?;
    if let Some(i) = accel_g.iter().position(|a| !a.is_finite()) {
        return Err(VehicleError::Pulse(format!(
            "acceleration at sample {} (t = {} s) is not finite",
            i + 1,
            t_s[i]
        )));
    }
    let filtered = cfc_filter(accel_g, dt, FEATURE_CFC);
    let (i_peak, peak_g) = argmax(&filtered);
    let (_, peak_g_raw) = argmax(accel_g);
    // Cumulative velocity change (m/s), trapezoidal.
    let mut dv = vec![0.0; filtered.len()];
    for i in 1..dv.len() {
        dv[i] = dv[i - 1] + 0.5 * (filtered[i] + filtered[i - 1]) * G0 * dt;
    }
    let (_, dv_max) = argmax(&dv);
    let v0 = v0.unwrap_or(dv_max);
    let mut x = vec![0.0; dv.len()];
    for i in 1..x.len() {
        x[i] = x[i - 1] + 0.5 * ((v0 - dv[i]) + (v0 - dv[i - 1])) * dt;
    }
    // Peak displacement: where the compartment first comes to rest in the chosen frame (the
    // end of forward travel); a compartment that never stops peaks at its largest travel.
    let (i_disp, peak_disp) = match (0..dv.len()).find(|&i| i > 0 && v0 - dv[i] <= 0.0) {
        Some(i) => (i, x[i]),
        None => argmax(&x),
    };
    Ok(PulseFeatures {
        delta_v_kph: dv_max * 3.6,
        peak_g,
        t_peak_ms: t_s[i_peak] * 1000.0,
        peak_disp_m: peak_disp,
        t_peak_disp_ms: t_s[i_disp] * 1000.0,
        peak_g_raw,
    })
}

/// First index of the maximum.
fn argmax(v: &[f64]) -> (usize, f64) {
    v.iter()
        .copied()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |best, (i, x)| {
            if x > best.1 {
                (i, x)
            } else {
                best
            }
        })
}
