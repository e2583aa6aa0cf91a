//! Adaptive Gauss–Kronrod quadrature (G7/K15, the QUADPACK QAG rule) on finite and infinite
//! intervals. The case-weight bins integrate fitted densities with it; every bin is also checked
//! against the distribution's CDF difference (see [`checked_bin`]).

/// Tolerances of one integral.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Tolerance {
    pub(crate) abs: f64,
    pub(crate) rel: f64,
    /// Most subintervals before giving up.
    pub(crate) max_intervals: usize,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance {
            abs: 1e-13,
            rel: 1e-12,
            max_intervals: 2000,
        }
    }
}

/// An integral with its error estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Integral {
    pub(crate) value: f64,
    /// Estimated absolute error (the Kronrod–Gauss difference summed over subintervals).
    pub(crate) error: f64,
    pub(crate) evaluations: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuadratureError {
    #[error("integral over [{a}, {b}] did not reach the tolerance: estimate {value} ± {error} after {intervals} subintervals")]
    NotConverged {
        a: f64,
        b: f64,
        value: f64,
        error: f64,
        intervals: usize,
    },
    #[error("integrand is not finite at x = {x} (integral over [{a}, {b}])")]
    NonFinite { a: f64, b: f64, x: f64 },
    #[error("bin [{a}, {b}]: quadrature {quadrature} and CDF difference {cdf} differ by {diff:e} (> {limit:e})")]
    CdfMismatch {
        a: f64,
        b: f64,
        quadrature: f64,
        cdf: f64,
        diff: f64,
        limit: f64,
    },
}

// Kronrod 15-point abscissae on [-1, 1] (non-negative half) and weights; the Gauss 7-point rule
// uses every other abscissa (QUADPACK qk15).
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// One K15 panel on [a, b]: (Kronrod estimate, |Kronrod − Gauss|).
fn kronrod15(f: &dyn Fn(f64) -> f64, a: f64, b: f64) -> Result<(f64, f64), f64> {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    if !fc.is_finite() {
        return Err(c);
    }
    let mut k = fc * WGK[7];
    let mut g = fc * WG[3];
    for (j, (&x, &wk)) in XGK.iter().zip(WGK.iter()).take(7).enumerate() {
        let (x1, x2) = (c - h * x, c + h * x);
        let (f1, f2) = (f(x1), f(x2));
        if !f1.is_finite() {
            return Err(x1);
        }
        if !f2.is_finite() {
            return Err(x2);
        }
        k += wk * (f1 + f2);
        if j % 2 == 1 {
            g += WG[j / 2] * (f1 + f2);
        }
    }
    Ok((k * h, ((k - g) * h).abs()))
}

/// ∫ f over a finite interval, by global adaptive bisection of the panel with the largest error.
fn finite(
    f: &dyn Fn(f64) -> f64,
    a: f64,
    b: f64,
    tol: &Tolerance,
    label: (f64, f64),
) -> Result<Integral, QuadratureError> {
    let nonfinite = |x| QuadratureError::NonFinite {
        a: label.0,
        b: label.1,
        x,
    };
    let (v, e) = kronrod15(f, a, b).map_err(nonfinite)?;
    let mut panels = vec![(a, b, v, e)];
    let mut evaluations = 15;
    loop {
        let value: f64 = panels.iter().map(|p| p.2).sum();
        let error: f64 = panels.iter().map(|p| p.3).sum();
        if error <= tol.abs.max(tol.rel * value.abs()) {
            return Ok(Integral {
                value,
                error,
                evaluations,
            });
        }
        if panels.len() >= tol.max_intervals {
            return Err(QuadratureError::NotConverged {
                a: label.0,
                b: label.1,
                value,
                error,
                intervals: panels.len(),
            });
        }
        let worst = panels
            .iter()
            .enumerate()
            .max_by(|x, y| x.1 .3.total_cmp(&y.1 .3))
            .map(|(i, _)| i)
            .unwrap_or(0);
        let (pa, pb, _, _) = panels.swap_remove(worst);
        let mid = 0.5 * (pa + pb);
        if mid <= pa || mid >= pb {
            // The panel can no longer be split in floating point.
            return Err(QuadratureError::NotConverged {
                a: label.0,
                b: label.1,
                value,
                error,
                intervals: panels.len() + 1,
            });
        }
        for (lo, hi) in [(pa, mid), (mid, pb)] {
            let (v, e) = kronrod15(f, lo, hi).map_err(nonfinite)?;
            panels.push((lo, hi, v, e));
            evaluations += 15;
        }
    }
}

/// ∫_a^b f(x) dx as the sum over the pieces between sorted interior `breakpoints`; each piece
/// gets the tolerance in proportion so the sum meets `tol`.
/// ∫_a^b f(x) dx; either end may be infinite (mapped onto a finite interval by
/// x = a + t/(1−t), x = b − (1−t)/t, or both halves around 0).
#[cfg(test)]
fn integrate(
    f: impl Fn(f64) -> f64,
    a: f64,
    b: f64,
    tol: &Tolerance,
) -> Result<Integral, QuadratureError> {
    integrate_dyn(&f, a, b, tol)
}

pub(crate) fn integrate_split(
    f: impl Fn(f64) -> f64,
    a: f64,
    b: f64,
    breakpoints: &[f64],
    tol: &Tolerance,
) -> Result<Integral, QuadratureError> {
    let mut edges = vec![a];
    edges.extend(breakpoints.iter().copied().filter(|&x| x > a && x < b));
    edges.push(b);
    let piece_tol = Tolerance {
        abs: tol.abs / (edges.len() - 1) as f64,
        ..*tol
    };
    let mut total = Integral {
        value: 0.0,
        error: 0.0,
        evaluations: 0,
    };
    for w in edges.windows(2) {
        let r = integrate_dyn(&f, w[0], w[1], &piece_tol)?;
        total.value += r.value;
        total.error += r.error;
        total.evaluations += r.evaluations;
    }
    Ok(total)
}

fn integrate_dyn(
    f: &dyn Fn(f64) -> f64,
    a: f64,
    b: f64,
    tol: &Tolerance,
) -> Result<Integral, QuadratureError> {
    if a == b {
        return Ok(Integral {
            value: 0.0,
            error: 0.0,
            evaluations: 0,
        });
    }
    if a > b {
        let r = integrate_dyn(f, b, a, tol)?;
        return Ok(Integral {
            value: -r.value,
            ..r
        });
    }
    let label = (a, b);
    match (a.is_finite(), b.is_finite()) {
        (true, true) => finite(f, a, b, tol, label),
        (true, false) => {
            let g = |t: f64| {
                let s = 1.0 - t;
                f(a + t / s) / (s * s)
            };
            finite(&g, 0.0, 1.0, tol, label)
        }
        (false, true) => {
            let g = |t: f64| f(b - (1.0 - t) / t) / (t * t);
            finite(&g, 0.0, 1.0, tol, label)
        }
        (false, false) => {
            let half = Tolerance {
                abs: tol.abs / 2.0,
                ..*tol
            };
            let lo = integrate_dyn(f, f64::NEG_INFINITY, 0.0, &half)?;
            let hi = integrate_dyn(f, 0.0, f64::INFINITY, &half)?;
            Ok(Integral {
                value: lo.value + hi.value,
                error: lo.error + hi.error,
                evaluations: lo.evaluations + hi.evaluations,
            })
        }
    }
}

/// A bin probability by quadrature of `pdf`, checked against `cdf(b) − cdf(a)`.
///
/// Returns the quadrature value and |quadrature − CDF difference|; the check fails above `limit`.
pub(crate) fn checked_bin(
    pdf: impl Fn(f64) -> f64,
    cdf_diff: f64,
    a: f64,
    b: f64,
    breakpoints: &[f64],
    tol: &Tolerance,
    limit: f64,
) -> Result<(f64, f64), QuadratureError> {
    let q = integrate_split(pdf, a, b, breakpoints, tol)?;
    let diff = (q.value - cdf_diff).abs();
    if diff.is_nan() || diff > limit {
        return Err(QuadratureError::CdfMismatch {
            a,
            b,
            quadrature: q.value,
            cdf: cdf_diff,
            diff,
            limit,
        });
    }
    Ok((q.value, diff))
}

#[cfg(test)]
mod tests {
    use super::*;
    use statrs::distribution::{Continuous, ContinuousCDF, Gamma, LogNormal, Normal, Weibull};

    #[test]
    fn polynomials_up_to_degree_22_are_exact_on_one_panel() {
        // K15 integrates polynomials of degree ≤ 22 exactly: ∫_0^1 x^22 = 1/23.
        let (k, _) = kronrod15(&|x: f64| x.powi(22), 0.0, 1.0).unwrap();
        assert!((k - 1.0 / 23.0).abs() < 1e-15);
    }

    #[test]
    fn closed_forms_on_finite_and_infinite_intervals() {
        let tol = Tolerance::default();
        let r = integrate(f64::sin, 0.0, std::f64::consts::PI, &tol).unwrap();
        assert!((r.value - 2.0).abs() < 1e-13, "{r:?}");
        let r = integrate(|x: f64| (-x).exp(), 0.0, f64::INFINITY, &tol).unwrap();
        assert!((r.value - 1.0).abs() < 1e-12, "{r:?}");
        let r = integrate(
            |x: f64| (-x * x).exp(),
            f64::NEG_INFINITY,
            f64::INFINITY,
            &tol,
        )
        .unwrap();
        assert!((r.value - std::f64::consts::PI.sqrt()).abs() < 1e-12);
        let r = integrate(|x: f64| 1.0 / (1.0 + x * x), f64::NEG_INFINITY, 1.0, &tol).unwrap();
        assert!((r.value - 0.75 * std::f64::consts::PI).abs() < 1e-11);
        // An integrable endpoint singularity: ∫_0^1 x^-1/2 = 2.
        let r = integrate(|x: f64| x.powf(-0.5), 0.0, 1.0, &tol);
        match r {
            Ok(r) => assert!((r.value - 2.0).abs() < 1e-9),
            Err(QuadratureError::NotConverged { value, .. }) => assert!((value - 2.0).abs() < 1e-6),
            Err(e) => panic!("{e}"),
        }
        let rev = integrate(f64::cos, 1.0, 0.0, &tol).unwrap();
        assert!((rev.value + 1f64.sin()).abs() < 1e-14);
    }

    #[test]
    fn density_bins_match_cdf_differences_to_1e_9() {
        let tol = Tolerance::default();
        let ln = LogNormal::new(3.2, 0.55).unwrap();
        let wb = Weibull::new(1.8, 30.0).unwrap();
        let ga = Gamma::new(3.5, 0.12).unwrap();
        let no = Normal::new(171.0, 9.5).unwrap();
        let edges = [0.0, 9.0, 17.5, 30.0, 44.5, 61.0, 80.0, f64::INFINITY];
        for w in edges.windows(2) {
            let (a, b) = (w[0], w[1]);
            for (pdf, cdf) in [
                (
                    Box::new(|x| ln.pdf(x)) as Box<dyn Fn(f64) -> f64>,
                    ln.cdf(b) - ln.cdf(a),
                ),
                (Box::new(|x| wb.pdf(x)), wb.cdf(b) - wb.cdf(a)),
                (Box::new(|x| ga.pdf(x)), ga.cdf(b) - ga.cdf(a)),
            ] {
                let (_, diff) = checked_bin(pdf, cdf, a, b, &[], &tol, 1e-9).unwrap();
                assert!(diff <= 1e-9);
            }
        }
        for (a, b) in [
            (f64::NEG_INFINITY, 163.0),
            (163.0, 181.5),
            (181.5, f64::INFINITY),
        ] {
            checked_bin(|x| no.pdf(x), no.cdf(b) - no.cdf(a), a, b, &[], &tol, 1e-9).unwrap();
        }
        // A wrong CDF is caught.
        let e = checked_bin(|x| no.pdf(x), 0.5, 163.0, 181.5, &[], &tol, 1e-9).unwrap_err();
        assert!(matches!(e, QuadratureError::CdfMismatch { .. }), "{e}");
    }

    #[test]
    fn non_finite_integrand_is_an_error() {
        let e = integrate(|x: f64| 1.0 / (x - 0.5), 0.0, 1.0, &Tolerance::default());
        // The midpoint node hits the pole exactly.
        assert!(matches!(e, Err(QuadratureError::NonFinite { .. })), "{e:?}");
    }
}
