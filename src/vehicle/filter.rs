//! SAE J211/1 channel frequency class (CFC) filtering: the 4-pole phaseless Butterworth filter of
//! J211/1 Appendix C (= ISO 6487 Annex A), with its constants in `pipelines/vehicles/sae-j211.toml`.

use serde::Deserialize;
use std::sync::OnceLock;

/// The J211 constants file (embedded).
pub(crate) const J211_TOML: &str = include_str!("../../pipelines/vehicles/sae-j211.toml");

/// Constants of the J211 filter and its response corridor.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct J211 {
    pub(crate) wd_factor: f64,
    pub passband_upper_db: f64,
    pub passband_lower_db: f64,
    pub fn_factor: f64,
    pub fn_upper_db: f64,
    pub fn_lower_db: f64,
    pub(crate) pad_cutoff_periods: f64,
}

impl J211 {
    /// The embedded constants (parsed once; the file is part of the build and tested).
    pub fn embedded() -> &'static J211 {
        static J: OnceLock<J211> = OnceLock::new();
        J.get_or_init(|| {
            toml::from_str(J211_TOML).expect("embedded pipelines/vehicles/sae-j211.toml is valid")
        })
    }

    /// The 2-pole section's coefficients (a0, a1, a2, b1, b2) for sample interval `dt_s`.
    pub(crate) fn coefficients(&self, dt_s: f64, cfc: f64) -> [f64; 5] {
        let wd = 2.0 * std::f64::consts::PI * cfc * self.wd_factor;
        let wa = (wd * dt_s / 2.0).sin() / (wd * dt_s / 2.0).cos();
        let s2 = std::f64::consts::SQRT_2;
        let den = 1.0 + s2 * wa + wa * wa;
        let a0 = wa * wa / den;
        [
            a0,
            2.0 * a0,
            a0,
            -2.0 * (wa * wa - 1.0) / den,
            (-1.0 + s2 * wa - wa * wa) / den,
        ]
    }

    /// The exact amplitude response of the forward–backward filter at `f_hz`: the squared
    /// magnitude of the bilinear-transformed 2-pole Butterworth section.
    pub fn response(&self, f_hz: f64, dt_s: f64, cfc: f64) -> f64 {
        let wa = (std::f64::consts::PI * cfc * self.wd_factor * dt_s).tan();
        let w = (std::f64::consts::PI * f_hz * dt_s).tan();
        1.0 / (1.0 + (w / wa).powi(4))
    }
}

/// Filter `samples` (uniform interval `dt_s`) with channel frequency class `cfc` as SAE J211/1
/// specifies: the 2-pole Butterworth section forward, then backward (zero phase).
pub fn cfc_filter(samples: &[f64], dt_s: f64, cfc: f64) -> Vec<f64> {
    let n = samples.len();
    if n < 3 {
        return samples.to_vec();
    }
    let j = J211::embedded();
    let c = j.coefficients(dt_s, cfc);
    let pad = ((j.pad_cutoff_periods / (j.wd_factor * cfc) / dt_s).ceil() as usize).min(n - 1);
    // Odd reflection about each end keeps value and slope continuous at the join.
    let (first, last) = (samples[0], samples[n - 1]);
    let mut x = Vec::with_capacity(n + 2 * pad);
    x.extend((1..=pad).rev().map(|k| 2.0 * first - samples[k]));
    x.extend_from_slice(samples);
    x.extend((1..=pad).map(|k| 2.0 * last - samples[n - 1 - k]));
    let mut y = section(&x, &c);
    y.reverse();
    let mut y = section(&y, &c);
    y.reverse();
    y.drain(..pad);
    y.truncate(n);
    y
}

/// One pass of the 2-pole section, started at rest on the first sample's value (the steady
/// state of a constant input, so a record that starts flat has no start-up transient).
fn section(x: &[f64], c: &[f64; 5]) -> Vec<f64> {
    let [a0, a1, a2, b1, b2] = *c;
    let mut y = vec![0.0; x.len()];
    let (mut x1, mut x2) = (x[0], x[0]);
    let (mut y1, mut y2) = (x[0], x[0]);
    for (i, &xi) in x.iter().enumerate() {
        let yi = a0 * xi + a1 * x1 + a2 * x2 + b1 * y1 + b2 * y2;
        y[i] = yi;
        x2 = x1;
        x1 = xi;
        y2 = y1;
        y1 = yi;
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_constants_parse_and_dc_gain_is_one() {
        let j = J211::embedded();
        assert_eq!(j.wd_factor, 2.0775);
        let [a0, a1, a2, b1, b2] = j.coefficients(1e-4, 60.0);
        assert!(((a0 + a1 + a2) / (1.0 - b1 - b2) - 1.0).abs() < 1e-12);
        let y = cfc_filter(&[3.0; 500], 1e-4, 60.0);
        assert!(y.iter().all(|v| (v - 3.0).abs() < 1e-9));
    }
}
