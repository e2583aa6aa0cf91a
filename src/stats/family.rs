//! The parametric families the statistics stage fits: delta-V (log-normal, Weibull, gamma) and
//! stature (normal, two-component normal mixtures), as one [`Dist`] type over statrs
//! distributions, with the unconstrained parametrisation the optimiser works in.

use serde::{Deserialize, Serialize};
use statrs::distribution::{Continuous, ContinuousCDF, Gamma, LogNormal, Normal, Weibull};
use statrs::statistics::Distribution;

/// A fitted family's name (the `family` column of `pdf_fits.parquet`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    Lognormal,
    Weibull,
    Gamma,
    Normal,
    /// Two normals, one per sex, each fitted to that sex's rows; mixing weight = weighted female share.
    SexMixture,
    /// Two normals fitted by weighted EM without the sex labels.
    NormalMixture,
}

impl Family {
    pub fn as_str(self) -> &'static str {
        match self {
            Family::Lognormal => "lognormal",
            Family::Weibull => "weibull",
            Family::Gamma => "gamma",
            Family::Normal => "normal",
            Family::SexMixture => "sex_mixture",
            Family::NormalMixture => "normal_mixture",
        }
    }

    pub(crate) fn n_params(self) -> usize {
        match self {
            Family::SexMixture | Family::NormalMixture => 5,
            _ => 2,
        }
    }

    pub(crate) fn param_names(self) -> &'static [&'static str] {
        match self {
            Family::Lognormal => &["mu", "sigma"],
            Family::Weibull => &["shape", "scale"],
            Family::Gamma => &["shape", "scale"],
            Family::Normal => &["mean", "sd"],
            Family::SexMixture | Family::NormalMixture => {
                &["weight_1", "mean_1", "sd_1", "mean_2", "sd_2"]
            }
        }
    }
}

/// A distribution of one of the families, with its natural parameters.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Dist {
    Lognormal(LogNormal),
    Weibull(Weibull),
    Gamma(Gamma),
    Normal(Normal),
    Mixture {
        family: Family,
        weight: f64,
        first: Normal,
        second: Normal,
    },
}

impl Dist {
    /// Build from natural parameters (see [`Family::param_names`]); `None` if out of range.
    pub(crate) fn new(family: Family, p: &[f64]) -> Option<Dist> {
        if p.len() != family.n_params() || p.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(match family {
            Family::Lognormal => Dist::Lognormal(LogNormal::new(p[0], p[1]).ok()?),
            Family::Weibull => Dist::Weibull(Weibull::new(p[0], p[1]).ok()?),
            Family::Gamma => {
                if p[1] <= 0.0 {
                    return None;
                }
                Dist::Gamma(Gamma::new(p[0], 1.0 / p[1]).ok()?)
            }
            Family::Normal => Dist::Normal(Normal::new(p[0], p[1]).ok()?),
            Family::SexMixture | Family::NormalMixture => {
                if !(0.0..=1.0).contains(&p[0]) {
                    return None;
                }
                Dist::Mixture {
                    family,
                    weight: p[0],
                    first: Normal::new(p[1], p[2]).ok()?,
                    second: Normal::new(p[3], p[4]).ok()?,
                }
            }
        })
    }

    /// From unconstrained optimiser coordinates (log of positive parameters).
    pub(crate) fn from_free(family: Family, x: &[f64]) -> Option<Dist> {
        match family {
            Family::Lognormal | Family::Normal => Dist::new(family, &[x[0], x[1].exp()]),
            Family::Weibull | Family::Gamma => Dist::new(family, &[x[0].exp(), x[1].exp()]),
            _ => None,
        }
    }

    /// The optimiser coordinates of a two-parameter distribution.
    pub(crate) fn to_free(&self) -> Vec<f64> {
        let p = self.params();
        match self.family() {
            Family::Lognormal | Family::Normal => vec![p[0], p[1].ln()],
            Family::Weibull | Family::Gamma => vec![p[0].ln(), p[1].ln()],
            _ => p,
        }
    }

    pub(crate) fn family(&self) -> Family {
        match self {
            Dist::Lognormal(_) => Family::Lognormal,
            Dist::Weibull(_) => Family::Weibull,
            Dist::Gamma(_) => Family::Gamma,
            Dist::Normal(_) => Family::Normal,
            Dist::Mixture { family, .. } => *family,
        }
    }

    /// Natural parameters, in the order of [`Family::param_names`].
    pub(crate) fn params(&self) -> Vec<f64> {
        match self {
            Dist::Lognormal(d) => vec![d.location(), d.scale()],
            Dist::Weibull(d) => vec![d.shape(), d.scale()],
            Dist::Gamma(d) => vec![d.shape(), 1.0 / d.rate()],
            Dist::Normal(d) => vec![
                d.mean().unwrap_or(f64::NAN),
                d.std_dev().unwrap_or(f64::NAN),
            ],
            Dist::Mixture {
                weight,
                first,
                second,
                ..
            } => {
                let m = |n: &Normal| {
                    (
                        n.mean().unwrap_or(f64::NAN),
                        n.std_dev().unwrap_or(f64::NAN),
                    )
                };
                let (m1, s1) = m(first);
                let (m2, s2) = m(second);
                vec![*weight, m1, s1, m2, s2]
            }
        }
    }

    /// "name=value,…" with full precision (the `parameters` column).
    pub(crate) fn param_string(&self) -> String {
        self.family()
            .param_names()
            .iter()
            .zip(self.params())
            .map(|(n, v)| format!("{n}={v}"))
            .collect::<Vec<_>>()
            .join(",")
    }

    pub(crate) fn pdf(&self, x: f64) -> f64 {
        match self {
            Dist::Lognormal(d) => d.pdf(x),
            Dist::Weibull(d) => d.pdf(x),
            Dist::Gamma(d) => d.pdf(x),
            Dist::Normal(d) => d.pdf(x),
            Dist::Mixture {
                weight,
                first,
                second,
                ..
            } => weight * first.pdf(x) + (1.0 - weight) * second.pdf(x),
        }
    }

    pub(crate) fn ln_pdf(&self, x: f64) -> f64 {
        match self {
            Dist::Lognormal(d) => d.ln_pdf(x),
            Dist::Weibull(d) => d.ln_pdf(x),
            Dist::Gamma(d) => d.ln_pdf(x),
            Dist::Normal(d) => d.ln_pdf(x),
            Dist::Mixture { .. } => self.pdf(x).ln(),
        }
    }

    pub(crate) fn cdf(&self, x: f64) -> f64 {
        if x == f64::INFINITY {
            return 1.0;
        }
        if x == f64::NEG_INFINITY {
            return 0.0;
        }
        match self {
            Dist::Lognormal(d) => d.cdf(x),
            Dist::Weibull(d) => d.cdf(x),
            Dist::Gamma(d) => d.cdf(x),
            Dist::Normal(d) => d.cdf(x),
            Dist::Mixture {
                weight,
                first,
                second,
                ..
            } => weight * first.cdf(x) + (1.0 - weight) * second.cdf(x),
        }
    }

    /// Survival function 1 − F(x), computed directly in the upper tail.
    pub(crate) fn sf(&self, x: f64) -> f64 {
        if x == f64::INFINITY {
            return 0.0;
        }
        if x == f64::NEG_INFINITY {
            return 1.0;
        }
        match self {
            Dist::Lognormal(d) => d.sf(x),
            Dist::Weibull(d) => d.sf(x),
            Dist::Gamma(d) => d.sf(x),
            Dist::Normal(d) => d.sf(x),
            Dist::Mixture {
                weight,
                first,
                second,
                ..
            } => weight * first.sf(x) + (1.0 - weight) * second.sf(x),
        }
    }

    /// P(a < X ≤ b), from whichever tail keeps precision.
    pub(crate) fn prob(&self, a: f64, b: f64) -> f64 {
        if a >= b {
            return 0.0;
        }
        if self.cdf(a) > 0.5 {
            (self.sf(a) - self.sf(b)).max(0.0)
        } else {
            (self.cdf(b) - self.cdf(a)).max(0.0)
        }
    }

    pub(crate) fn mean(&self) -> f64 {
        match self {
            Dist::Lognormal(d) => d.mean().unwrap_or(f64::NAN),
            Dist::Weibull(d) => d.mean().unwrap_or(f64::NAN),
            Dist::Gamma(d) => d.mean().unwrap_or(f64::NAN),
            Dist::Normal(d) => d.mean().unwrap_or(f64::NAN),
            Dist::Mixture { .. } => {
                let p = self.params();
                p[0] * p[1] + (1.0 - p[0]) * p[3]
            }
        }
    }

    /// Points that bracket where the density lives (each component's mean ± 0, 1, 2, 4, 8, 16,
    /// 32 sd). Quadrature splits bins there, so an adaptive rule that samples a long or
    /// semi-infinite bin coarsely cannot step over a narrow peak and report false convergence.
    pub(crate) fn breakpoints(&self) -> Vec<f64> {
        let centres: Vec<(f64, f64)> = match self {
            Dist::Mixture { first, second, .. } => vec![
                (
                    first.mean().unwrap_or(f64::NAN),
                    first.std_dev().unwrap_or(f64::NAN),
                ),
                (
                    second.mean().unwrap_or(f64::NAN),
                    second.std_dev().unwrap_or(f64::NAN),
                ),
            ],
            _ => vec![(self.mean(), self.sd())],
        };
        let mut out: Vec<f64> = centres
            .into_iter()
            .filter(|(m, s)| m.is_finite() && s.is_finite() && *s > 0.0)
            .flat_map(|(m, s)| {
                [0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0]
                    .into_iter()
                    .flat_map(move |k| [m - k * s, m + k * s])
            })
            .collect();
        out.sort_by(f64::total_cmp);
        out.dedup();
        out
    }

    pub(crate) fn sd(&self) -> f64 {
        match self {
            Dist::Lognormal(d) => d.std_dev().unwrap_or(f64::NAN),
            Dist::Weibull(d) => d.std_dev().unwrap_or(f64::NAN),
            Dist::Gamma(d) => d.std_dev().unwrap_or(f64::NAN),
            Dist::Normal(d) => d.std_dev().unwrap_or(f64::NAN),
            Dist::Mixture { .. } => {
                let p = self.params();
                let m = self.mean();
                let second_moment =
                    p[0] * (p[2] * p[2] + p[1] * p[1]) + (1.0 - p[0]) * (p[4] * p[4] + p[3] * p[3]);
                (second_moment - m * m).max(0.0).sqrt()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_round_trip_and_free_coordinates_invert() {
        for (f, p) in [
            (Family::Lognormal, vec![3.1, 0.6]),
            (Family::Weibull, vec![1.7, 28.0]),
            (Family::Gamma, vec![3.0, 9.0]),
            (Family::Normal, vec![170.0, 10.0]),
        ] {
            let d = Dist::new(f, &p).unwrap();
            for (a, b) in d.params().iter().zip(&p) {
                assert!((a - b).abs() < 1e-12);
            }
            let back = Dist::from_free(f, &d.to_free()).unwrap();
            for (a, b) in back.params().iter().zip(&p) {
                assert!((a - b).abs() < 1e-12 * b.abs().max(1.0));
            }
        }
        // gamma scale parametrisation: mean = shape · scale.
        let g = Dist::new(Family::Gamma, &[3.0, 9.0]).unwrap();
        assert!((g.mean() - 27.0).abs() < 1e-12);
        assert!(Dist::new(Family::Weibull, &[-1.0, 2.0]).is_none());
        assert!(Dist::new(Family::SexMixture, &[1.5, 1.0, 1.0, 1.0, 1.0]).is_none());
    }

    #[test]
    fn mixture_moments_and_tails() {
        let d = Dist::new(Family::SexMixture, &[0.5, 160.0, 6.0, 176.0, 7.0]).unwrap();
        assert!((d.mean() - 168.0).abs() < 1e-12);
        // Var = E[var] + Var[mean] = (36 + 49)/2 + 64.
        assert!((d.sd() - (42.5f64 + 64.0).sqrt()).abs() < 1e-12);
        assert!((d.cdf(168.0) + d.sf(168.0) - 1.0).abs() < 1e-15);
        let l = Dist::new(Family::Lognormal, &[3.0, 0.5]).unwrap();
        assert!((l.prob(0.0, f64::INFINITY) - 1.0).abs() < 1e-15);
        assert!(l.prob(300.0, 400.0) > 0.0);
    }
}
