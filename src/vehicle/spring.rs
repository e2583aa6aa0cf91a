//! One nonlinear load-path spring: piecewise-linear static loading curve with an initial gap,
//! linear unloading from the largest deflection reached (hysteresis) and reloading along the same
//! line, compression only, and a rate-dependent dynamic magnifier.
//!
//! Deflection δ is compression positive: δ = x_rear − x_front. With e = δ − gap the effective
//! crush, the static force is F_load(e) at or beyond the largest crush e_max reached so far and
//! F_max − k_u·(e_max − e) (floored at zero) below it. The unloading slope must be at least the
//! steepest loading segment, so the unloading line never crosses the loading curve: reloading meets
//! it exactly at e_max, the stored (recoverable) energy is F²/(2 k_u) and the energy dissipated by
//! crush is ∫₀^e_max F_load − F_max²/(2 k_u) in closed form.

use serde::{Deserialize, Serialize};

use super::InvalidSpec;

/// The dynamic magnifier: the static force is multiplied by a factor of the deflection rate.
/// SISAME's exact form is not public, so the form and its constants are model data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "form", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum Magnifier {
    /// No rate effect.
    #[default]
    None,
    /// F = F_s(δ)·(1 + c·δ̇) with δ̇ signed (m/s), floored at zero force: on loading the rate term
    /// adds force, on unloading it removes force, so it always dissipates energy.
    Linear { c_s_per_m: f64 },
    /// F = F_s(δ)·f(δ̇) on loading, f tabulated against rate (m/s) and interpolated linearly
    /// (held constant beyond the table); factor 1 on unloading.
    Table {
        rate_mps: Vec<f64>,
        factor: Vec<f64>,
    },
}

impl Magnifier {
    /// The factor on the static force at deflection rate `rate` (m/s, compression positive).
    #[inline(always)]
    pub(crate) fn factor(&self, rate: f64) -> f64 {
        match self {
            Magnifier::None => 1.0,
            Magnifier::Linear { c_s_per_m } => (1.0 + c_s_per_m * rate).max(0.0),
            Magnifier::Table { rate_mps, factor } => {
                if rate <= 0.0 {
                    1.0
                } else {
                    interp(rate_mps, factor, rate)
                }
            }
        }
    }

    /// [`Magnifier::factor`] and its derivative in the rate (0 where the factor is held or
    /// floored), for the interface balance's Newton steps.
    #[inline(always)]
    pub(crate) fn factor_slope(&self, rate: f64) -> (f64, f64) {
        match self {
            Magnifier::None => (1.0, 0.0),
            Magnifier::Linear { c_s_per_m } => {
                let x = (1.0 + c_s_per_m * rate).max(0.0);
                (x, if x > 0.0 { *c_s_per_m } else { 0.0 })
            }
            Magnifier::Table { rate_mps, factor } => {
                if rate <= 0.0 {
                    (1.0, 0.0)
                } else {
                    (
                        interp(rate_mps, factor, rate),
                        interp_slope(rate_mps, factor, rate),
                    )
                }
            }
        }
    }

    pub(crate) fn validate(&self) -> Result<(), InvalidSpec> {
        match self {
            Magnifier::None => Ok(()),
            Magnifier::Linear { c_s_per_m } => {
                if c_s_per_m.is_finite() && *c_s_per_m >= 0.0 {
                    Ok(())
                } else {
                    Err(InvalidSpec(format!(
                        "magnifier c_s_per_m = {c_s_per_m} must be ≥ 0 and finite"
                    )))
                }
            }
            Magnifier::Table { rate_mps, factor } => {
                if rate_mps.len() != factor.len() || rate_mps.is_empty() {
                    return Err(InvalidSpec(format!(
                        "magnifier table has {} rates and {} factors (need equal, ≥ 1)",
                        rate_mps.len(),
                        factor.len()
                    )));
                }
                if rate_mps
                    .windows(2)
                    .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
                {
                    return Err(InvalidSpec("magnifier table rates must increase".into()));
                }
                if let Some(f) = factor.iter().find(|f| !(f.is_finite() && **f >= 1.0)) {
                    return Err(InvalidSpec(format!(
                        "magnifier table factor {f} must be ≥ 1 (the rate term dissipates)"
                    )));
                }
                Ok(())
            }
        }
    }
}

/// Linear interpolation in a table, held constant outside it.
fn interp(x: &[f64], y: &[f64], at: f64) -> f64 {
    if at <= x[0] {
        return y[0];
    }
    for i in 1..x.len() {
        if at <= x[i] {
            let w = (at - x[i - 1]) / (x[i] - x[i - 1]);
            return y[i - 1] + w * (y[i] - y[i - 1]);
        }
    }
    y[y.len() - 1]
}

/// The slope of [`interp`] at `at` (0 outside the table; at a breakpoint, the segment's that
/// `interp` reads there).
fn interp_slope(x: &[f64], y: &[f64], at: f64) -> f64 {
    if at <= x[0] {
        return 0.0;
    }
    for i in 1..x.len() {
        if at <= x[i] {
            return (y[i] - y[i - 1]) / (x[i] - x[i - 1]);
        }
    }
    0.0
}

/// A spring as written in a model file (forces in kN, deflections in m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringSpec {
    pub name: String,
    /// The node behind the spring (a mass name).
    pub(crate) rear: String,
    /// The node in front of it: a mass name, or `barrier` (the wall, or the interface plane in a
    /// head-on crash).
    pub(crate) front: String,
    /// Initial gap before the spring takes load, m.
    #[serde(default)]
    pub gap_m: f64,
    /// Static loading curve: [crush m, force kN] points from [0, 0], crush increasing; extended
    /// beyond the last point with the last segment's slope. The force may fall between points —
    /// meant: a crush zone's force drops after it buckles — but the last segment must not fall,
    /// or the extension would take the force to zero and let the structure crush without limit.
    pub curve: Vec<[f64; 2]>,
    /// Unloading (and reloading) slope, kN/m.
    pub unload_kn_per_m: f64,
    /// Overrides the model's magnifier for this spring.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) magnifier: Option<Magnifier>,
    /// What the spring represents.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub(crate) note: String,
}

/// History of a spring: the largest crush reached and the static force there.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct SpringState {
    pub(crate) e_max: f64,
    pub(crate) f_max: f64,
}

/// A spring compiled for simulation: SI units, stiffness factor applied.
#[derive(Debug, Clone)]
pub(crate) struct Spring {
    pub(crate) gap: f64,
    /// Crush breakpoints, m.
    d: Vec<f64>,
    /// Forces at the breakpoints, N.
    f: Vec<f64>,
    /// ∫₀^d[i] F_load, J.
    area: Vec<f64>,
    /// Slope of segment i (from breakpoint i to i + 1), N/m: the curve is then one
    /// multiply-add at any crush, no division.
    slope: Vec<f64>,
    /// Slope beyond the last breakpoint, N/m.
    tail_slope: f64,
    /// Unloading slope, N/m.
    pub(crate) k_u: f64,
    pub(crate) magnifier: Magnifier,
}

impl Spring {
    /// Compile a spec, scaling every force (and the unloading slope with it) by `stiffness`.
    pub(crate) fn compile(
        spec: &SpringSpec,
        magnifier: &Magnifier,
        stiffness: f64,
    ) -> Result<Self, InvalidSpec> {
        let c = &spec.curve;
        if c.len() < 2 {
            return Err(InvalidSpec(format!(
                "curve has {} points; need at least 2",
                c.len()
            )));
        }
        if c[0] != [0.0, 0.0] {
            return Err(InvalidSpec(format!(
                "curve must start at [0, 0], found [{}, {}]",
                c[0][0], c[0][1]
            )));
        }
        for (i, p) in c.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite() && p[1] >= 0.0) {
                return Err(InvalidSpec(format!(
                    "curve point {} = [{}, {}]: forces must be finite and ≥ 0",
                    i + 1,
                    p[0],
                    p[1]
                )));
            }
            if i > 0 && p[0].partial_cmp(&c[i - 1][0]) != Some(std::cmp::Ordering::Greater) {
                return Err(InvalidSpec(format!(
                    "curve point {}: crush {} m does not increase on {} m",
                    i + 1,
                    p[0],
                    c[i - 1][0]
                )));
            }
        }
        if !(spec.gap_m.is_finite() && spec.gap_m >= 0.0) {
            return Err(InvalidSpec(format!("gap_m = {} must be ≥ 0", spec.gap_m)));
        }
        let slopes: Vec<f64> = c
            .windows(2)
            .map(|w| (w[1][1] - w[0][1]) / (w[1][0] - w[0][0]))
            .collect();
        // A falling segment inside the curve is buckling and fine (unloading at k_u ≥ every
        // slope keeps the loading curve above the unloading line, so crush still dissipates);
        // a falling last segment is extrapolated to zero force.
        let last = slopes[slopes.len() - 1];
        if last < 0.0 {
            return Err(InvalidSpec(format!(
                "curve's last segment falls ({last:.1} kN/m, from [{}, {}] to [{}, {}]): the curve is \
                 extended beyond its last point with that slope, so the force would fall to zero and \
                 the structure crush without limit; end it with a flat or rising segment (a falling \
                 segment before the end, a buckling load path, is allowed)",
                c[c.len() - 2][0],
                c[c.len() - 2][1],
                c[c.len() - 1][0],
                c[c.len() - 1][1]
            )));
        }
        let steepest = slopes.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !(spec.unload_kn_per_m.is_finite() && spec.unload_kn_per_m >= steepest) {
            return Err(InvalidSpec(format!(
                "unload_kn_per_m = {} must be at least the steepest loading segment ({steepest:.1} kN/m), \
                 so that unloading never crosses the loading curve",
                spec.unload_kn_per_m
            )));
        }
        if !(stiffness.is_finite() && stiffness > 0.0) {
            return Err(InvalidSpec(format!(
                "stiffness factor {stiffness} must be positive"
            )));
        }
        let mag = spec.magnifier.as_ref().unwrap_or(magnifier).clone();
        mag.validate()?;
        let scale = 1000.0 * stiffness;
        let d: Vec<f64> = c.iter().map(|p| p[0]).collect();
        let f: Vec<f64> = c.iter().map(|p| p[1] * scale).collect();
        let mut area = vec![0.0; d.len()];
        for i in 1..d.len() {
            area[i] = area[i - 1] + 0.5 * (f[i] + f[i - 1]) * (d[i] - d[i - 1]);
        }
        let tail_slope = slopes[slopes.len() - 1] * scale;
        let slope: Vec<f64> = (1..d.len())
            .map(|i| (f[i] - f[i - 1]) / (d[i] - d[i - 1]))
            .collect();
        Ok(Spring {
            gap: spec.gap_m,
            d,
            f,
            area,
            slope,
            tail_slope,
            k_u: spec.unload_kn_per_m * scale,
            magnifier: mag,
        })
    }

    /// Segment index containing crush `e` (the last segment extends to infinity).
    #[inline]
    fn segment(&self, e: f64) -> usize {
        let n = self.d.len();
        let mut i = 1;
        while i < n - 1 && e > self.d[i] {
            i += 1;
        }
        i
    }

    /// The static loading curve at crush `e` ≥ 0, N.
    #[inline(always)]
    pub(crate) fn load(&self, e: f64) -> f64 {
        self.load_in(self.segment(e), e)
    }

    /// The loading curve at crush `e` in segment `i` (as [`Spring::segment`] finds it).
    #[inline(always)]
    fn load_in(&self, i: usize, e: f64) -> f64 {
        let n = self.d.len();
        if i == n - 1 && e > self.d[n - 1] {
            return (self.f[n - 1] + self.tail_slope * (e - self.d[n - 1])).max(0.0);
        }
        self.f[i - 1] + (e - self.d[i - 1]) * self.slope[i - 1]
    }

    /// ∫₀^e F_load, J (exact for the piecewise-linear curve).
    pub(crate) fn load_area(&self, e: f64) -> f64 {
        if e <= 0.0 {
            return 0.0;
        }
        let i = self.segment(e);
        let (d0, f0) = (self.d[i - 1], self.f[i - 1]);
        self.area[i - 1] + 0.5 * (f0 + self.load_in(i, e)) * (e - d0)
    }

    /// Static force at deflection `delta` given the history, N.
    #[inline(always)]
    pub(crate) fn static_force(&self, st: &SpringState, delta: f64) -> f64 {
        let e = delta - self.gap;
        if e <= 0.0 {
            0.0
        } else if e >= st.e_max {
            self.load(e)
        } else {
            (st.f_max - self.k_u * (st.e_max - e)).max(0.0)
        }
    }

    /// Total (magnified) force at deflection `delta` and rate `rate`, N.
    #[inline(always)]
    pub(crate) fn force(&self, st: &SpringState, delta: f64, rate: f64) -> (f64, f64) {
        let fs = self.static_force(st, delta);
        if fs == 0.0 {
            return (0.0, 0.0);
        }
        (fs * self.magnifier.factor(rate), fs)
    }

    /// [`Spring::force`]'s total force (the same value to the bit) with its derivative in the
    /// deflection, the rate being `(delta − last deflection) · inv_dt`: the slope of the
    /// branch the static force takes (0 where it is floored at zero) times the magnifier, plus
    /// the static force times the magnifier's slope in the rate times `inv_dt`.
    #[inline(always)]
    pub(crate) fn force_slope(
        &self,
        st: &SpringState,
        delta: f64,
        rate: f64,
        inv_dt: f64,
    ) -> (f64, f64) {
        let (fs, ks) = self.static_force_slope(st, delta);
        if fs == 0.0 {
            return (0.0, 0.0);
        }
        let (m, dm) = self.magnifier.factor_slope(rate);
        (fs * m, ks * m + fs * dm * inv_dt)
    }

    /// [`Spring::static_force`] (the same value to the bit) and its slope dF/dδ.
    #[inline(always)]
    fn static_force_slope(&self, st: &SpringState, delta: f64) -> (f64, f64) {
        let e = delta - self.gap;
        if e <= 0.0 {
            return (0.0, 0.0);
        }
        if e >= st.e_max {
            let i = self.segment(e);
            let n = self.d.len();
            if i == n - 1 && e > self.d[n - 1] {
                let f = (self.f[n - 1] + self.tail_slope * (e - self.d[n - 1])).max(0.0);
                return if f > 0.0 {
                    (f, self.tail_slope)
                } else {
                    (0.0, 0.0)
                };
            }
            return (
                self.f[i - 1] + (e - self.d[i - 1]) * self.slope[i - 1],
                self.slope[i - 1],
            );
        }
        let f = (st.f_max - self.k_u * (st.e_max - e)).max(0.0);
        if f > 0.0 {
            (f, self.k_u)
        } else {
            (0.0, 0.0)
        }
    }

    /// Advance the history to deflection `delta` (called once per accepted step), given the
    /// static force `fs` this step's [`Spring::force`] returned there: on new crush that force
    /// is the loading curve's value at `delta` (`static_force`'s first branch), so the curve is
    /// not evaluated a second time.
    #[inline]
    pub(crate) fn commit_loaded(&self, st: &mut SpringState, delta: f64, fs: f64) {
        let e = delta - self.gap;
        if e > st.e_max {
            debug_assert_eq!(fs.to_bits(), self.load(e).to_bits());
            st.e_max = e;
            st.f_max = fs;
        }
    }

    /// The deflection beyond which the spring carries load again, given its history.
    pub(crate) fn engage_deflection(&self, st: &SpringState) -> f64 {
        self.gap + (st.e_max - st.f_max / self.k_u).max(0.0)
    }

    /// Recoverable elastic energy at static force `fs`, J.
    pub(crate) fn stored(&self, fs: f64) -> f64 {
        fs * fs / (2.0 * self.k_u)
    }

    /// Energy dissipated by crush so far (loading area minus what unloading returns), J.
    pub(crate) fn crush_dissipated(&self, st: &SpringState) -> f64 {
        self.load_area(st.e_max) - st.f_max * st.f_max / (2.0 * self.k_u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Commit deflection `d` as the integrator does, with the static force there.
    fn commit(s: &Spring, st: &mut SpringState, d: f64) {
        let fs = s.static_force(st, d);
        s.commit_loaded(st, d, fs);
    }

    fn spec(curve: Vec<[f64; 2]>, unload: f64, gap: f64) -> SpringSpec {
        SpringSpec {
            name: "k".into(),
            rear: "body".into(),
            front: "barrier".into(),
            gap_m: gap,
            curve,
            unload_kn_per_m: unload,
            magnifier: None,
            note: String::new(),
        }
    }

    #[test]
    fn loading_unloading_reloading_follow_the_rules() {
        let s = Spring::compile(
            &spec(vec![[0.0, 0.0], [0.1, 100.0], [0.3, 150.0]], 2000.0, 0.05),
            &Magnifier::None,
            1.0,
        )
        .unwrap();
        let mut st = SpringState::default();
        assert_eq!(s.static_force(&st, 0.04), 0.0, "inside the gap");
        // Load to crush 0.2 m: 100 kN + 0.1·250 kN/m·1000 = 125 kN.
        commit(&s, &mut st, 0.25);
        assert!((s.static_force(&st, 0.25) - 125e3).abs() < 1e-6);
        // Unload 0.01 m along 2000 kN/m: 105 kN; reload returns on the same line.
        assert!((s.static_force(&st, 0.24) - 105e3).abs() < 1e-6);
        commit(&s, &mut st, 0.24);
        assert!((s.static_force(&st, 0.245) - 115e3).abs() < 1e-6);
        // Fully unloaded below the permanent set 0.2 − 125/2000 = 0.1375 m crush.
        assert_eq!(s.static_force(&st, 0.05 + 0.137), 0.0);
        // Beyond e_max it follows the loading curve, and past the last point its last slope.
        assert!((s.static_force(&st, 0.05 + 0.4) - 175e3).abs() < 1e-6);
        // Loop area: loading area to 0.2 m minus the returned triangle.
        let area = 0.5 * 100e3 * 0.1 + 0.5 * (100e3 + 125e3) * 0.1;
        let returned = 125e3 * 125e3 / (2.0 * 2e6);
        assert!((s.crush_dissipated(&st) - (area - returned)).abs() < 1e-6);
    }

    #[test]
    fn stiffness_factor_scales_forces_and_keeps_the_permanent_set() {
        let sp = spec(vec![[0.0, 0.0], [0.2, 200.0]], 3000.0, 0.0);
        let a = Spring::compile(&sp, &Magnifier::None, 1.0).unwrap();
        let b = Spring::compile(&sp, &Magnifier::None, 0.85).unwrap();
        let (mut sa, mut sb) = (SpringState::default(), SpringState::default());
        commit(&a, &mut sa, 0.15);
        commit(&b, &mut sb, 0.15);
        for d in [0.05, 0.1, 0.12, 0.15, 0.3] {
            let (fa, fb) = (a.static_force(&sa, d), b.static_force(&sb, d));
            assert!((fb - 0.85 * fa).abs() < 1e-6 * fa.max(1.0), "at {d}");
        }
    }

    #[test]
    fn invalid_curves_are_rejected_with_reasons() {
        let m = Magnifier::None;
        let e = Spring::compile(&spec(vec![[0.0, 0.0], [0.1, 100.0]], 500.0, 0.0), &m, 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("steepest loading segment"), "{e}");
        let e = Spring::compile(
            &spec(vec![[0.0, 0.0], [0.1, 10.0], [0.1, 20.0]], 1e4, 0.0),
            &m,
            1.0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("point 3"), "{e}");
        let e = Spring::compile(&spec(vec![[0.0, 5.0], [0.1, 10.0]], 1e4, 0.0), &m, 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("start at [0, 0]"), "{e}");
    }

    #[test]
    fn magnifier_forms() {
        let lin = Magnifier::Linear { c_s_per_m: 0.02 };
        assert!((lin.factor(10.0) - 1.2).abs() < 1e-12);
        assert!((lin.factor(-10.0) - 0.8).abs() < 1e-12);
        assert_eq!(lin.factor(-100.0), 0.0);
        let tab = Magnifier::Table {
            rate_mps: vec![0.0, 10.0],
            factor: vec![1.0, 1.4],
        };
        assert!((tab.factor(5.0) - 1.2).abs() < 1e-12);
        assert_eq!(tab.factor(50.0), 1.4);
        assert_eq!(tab.factor(-5.0), 1.0);
        assert!(Magnifier::Table {
            rate_mps: vec![0.0],
            factor: vec![0.9]
        }
        .validate()
        .is_err());
    }

    #[test]
    fn a_buckling_dip_is_allowed_a_falling_tail_is_not() {
        // Peak, drop after buckling, then a stiffening tail: a real crush-zone shape.
        let s = Spring::compile(
            &spec(
                vec![[0.0, 0.0], [0.1, 200.0], [0.2, 120.0], [0.4, 180.0]],
                3000.0,
                0.0,
            ),
            &Magnifier::None,
            1.0,
        )
        .unwrap();
        assert!((s.load(0.15) - 160_000.0).abs() < 1e-6);
        // Unloading from inside the dip never goes above the loading curve that led there.
        let st = SpringState {
            e_max: 0.15,
            f_max: s.load(0.15),
        };
        for k in 0..=15 {
            let e = 0.01 * k as f64;
            assert!(s.static_force(&st, e) <= s.load(e) + 1e-9, "e = {e}");
        }
        let e = Spring::compile(
            &spec(vec![[0.0, 0.0], [0.1, 200.0], [0.3, 150.0]], 3000.0, 0.0),
            &Magnifier::None,
            1.0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("last segment falls"), "{e}");
    }

    /// The force with its slope is the force to the bit, and the slope is the derivative: a
    /// central difference inside every branch (gap, loading segments and tail, unloading,
    /// unloading floored at zero) for each magnifier form, the rate moving with the deflection.
    #[test]
    fn the_force_slope_is_the_derivative_of_the_force() {
        let curve = vec![[0.0, 0.0], [0.1, 200.0], [0.2, 120.0], [0.4, 180.0]];
        let magnifiers = [
            Magnifier::None,
            Magnifier::Linear { c_s_per_m: 0.01 },
            Magnifier::Table {
                rate_mps: vec![0.0, 5.0, 20.0],
                factor: vec![1.0, 1.2, 1.5],
            },
        ];
        let inv_dt = 1e5;
        let last = 0.02; // the deflection of the step before: rates of 0.3 to 50 m/s
        for mag in &magnifiers {
            let s = Spring::compile(&spec(curve.clone(), 3000.0, 0.02), mag, 1.0).unwrap();
            let fresh = SpringState::default();
            let crushed = SpringState {
                e_max: 0.3,
                f_max: s.load(0.3),
            };
            // (history, deflection, expected branch slope of the static force)
            let cases = [
                (fresh, 0.01, Some(0.0)),  // inside the gap
                (fresh, 0.07, None),       // first segment
                (fresh, 0.17, None),       // falling segment
                (fresh, 0.5, None),        // beyond the last point
                (crushed, 0.31, None),     // unloading line near e_max
                (crushed, 0.3, None),      // unloading
                (crushed, 0.4, None),      // reloaded beyond e_max
                (crushed, 0.1, Some(0.0)), // unloading floored at zero
            ];
            for (st, d, ks) in cases {
                let rate = (d - last) * inv_dt;
                let (f, slope) = s.force_slope(&st, d, rate, inv_dt);
                assert_eq!(
                    f.to_bits(),
                    s.force(&st, d, rate).0.to_bits(),
                    "{mag:?} at {d}"
                );
                let h = 1e-9;
                let at = |x: f64| s.force(&st, x, (x - last) * inv_dt).0;
                let numeric = (at(d + h) - at(d - h)) / (2.0 * h);
                let tol = 1e-6 * numeric.abs().max(1e3);
                assert!(
                    (slope - numeric).abs() <= tol,
                    "{mag:?} at {d}: slope {slope}, difference quotient {numeric}"
                );
                if ks == Some(0.0) {
                    assert_eq!(slope, 0.0, "{mag:?} at {d}");
                }
            }
        }
    }
}
