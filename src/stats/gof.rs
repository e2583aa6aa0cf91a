//! Goodness of fit of a weighted fit: the weighted Kolmogorov–Smirnov distance over the exact
//! rows, and a Pearson chi-square over bins that every row (exact or interval) falls in, scaled
//! to the Kish effective sample size (a first-order design correction; the p-value is indicative).

use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::family::Dist;
use super::mle::{Sample, Value};

/// sup |F̂_w(x) − F(x)| over the exact rows (`None` without exact rows).
pub(crate) fn weighted_ks(s: &Sample, d: &Dist) -> Option<f64> {
    let pts = s.exact_sorted();
    if pts.is_empty() {
        return None;
    }
    let total: f64 = pts.iter().map(|p| p.1).sum();
    let mut below = 0.0;
    let mut dmax: f64 = 0.0;
    let mut i = 0;
    while i < pts.len() {
        let x = pts[i].0;
        let mut w = 0.0;
        while i < pts.len() && pts[i].0 == x {
            w += pts[i].1;
            i += 1;
        }
        let f = d.cdf(x);
        dmax = dmax.max((f - below / total).abs());
        below += w;
        dmax = dmax.max((f - below / total).abs());
    }
    Some(dmax)
}

/// A binned chi-square statistic. `Default`: not computed (statistic 0, df 0, no p-value), as
/// in a replicate's fits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct ChiSquare {
    pub(crate) statistic: f64,
    pub(crate) df: usize,
    /// `None` when df = 0.
    pub(crate) p_value: Option<f64>,
}

/// An observation outside every goodness-of-fit bin.
#[derive(Debug, thiserror::Error)]
#[error("observation {value:?} falls in no goodness-of-fit bin of {edges:?}")]
pub struct NoBin {
    pub(crate) value: Value,
    pub(crate) edges: Vec<f64>,
}

/// Pearson X² = n_eff Σ (ô_k − e_k)² / e_k over bins [edges_k, edges_k+1). Interval rows must
/// lie inside one bin (as the GV.DVEST bands do); others are an error naming the interval.
pub(crate) fn binned_chi_square(
    s: &Sample,
    d: &Dist,
    edges: &[f64],
    n_params: usize,
) -> Result<ChiSquare, NoBin> {
    let k = edges.len().saturating_sub(1);
    let mut obs = vec![0.0; k];
    for o in &s.obs {
        let bin = match o.value {
            Value::Exact(x) => edges
                .windows(2)
                .position(|e| x >= e[0] && x < e[1])
                .or_else(|| (x == edges[k]).then_some(k - 1)),
            Value::Interval(a, b) => edges.windows(2).position(|e| e[0] <= a && b <= e[1]),
        };
        match bin {
            Some(i) => obs[i] += o.weight,
            None => {
                return Err(NoBin {
                    value: o.value,
                    edges: edges.to_vec(),
                })
            }
        }
    }
    let total: f64 = obs.iter().sum();
    let mut x2 = 0.0;
    for (i, o) in obs.iter().enumerate() {
        let e = d.prob(edges[i], edges[i + 1]);
        if e > 0.0 {
            x2 += (o / total - e).powi(2) / e;
        } else if *o > 0.0 {
            x2 = f64::INFINITY;
        }
    }
    let statistic = s.effective_n * x2;
    let df = k.saturating_sub(1 + n_params);
    let p_value = if df > 0 {
        ChiSquared::new(df as f64).ok().map(|c| c.sf(statistic))
    } else {
        None
    };
    Ok(ChiSquare {
        statistic,
        df,
        p_value,
    })
}

/// Edges at the weighted empirical deciles of the exact rows (−∞ and +∞ outside).
pub(crate) fn decile_edges(s: &Sample) -> Vec<f64> {
    let pts = s.exact_sorted();
    let total: f64 = pts.iter().map(|p| p.1).sum();
    let mut edges = vec![f64::NEG_INFINITY];
    let mut cum = 0.0;
    let mut next = 1;
    for (x, w) in pts {
        cum += w;
        while next < 10 && cum >= total * next as f64 / 10.0 {
            if edges.last().is_some_and(|l| x > *l) {
                edges.push(x);
            }
            next += 1;
        }
    }
    edges.push(f64::INFINITY);
    edges
}

#[cfg(test)]
mod tests {
    use super::super::family::Family;
    use super::super::mle::Obs;
    use super::*;

    fn sample(xs: &[f64]) -> Sample {
        Sample::new(
            xs.iter()
                .map(|&x| Obs {
                    value: Value::Exact(x),
                    weight: 1.0,
                })
                .collect(),
        )
    }

    #[test]
    fn ks_of_uniform_quantiles_is_one_over_2n() {
        // Points at the (i − ½)/n quantiles of N(0,1) give D = 1/(2n) exactly.
        let n = 50;
        let d = Dist::new(Family::Normal, &[0.0, 1.0]).unwrap();
        let nd = statrs::distribution::Normal::new(0.0, 1.0).unwrap();
        let xs: Vec<f64> = (1..=n)
            .map(|i| nd.inverse_cdf((i as f64 - 0.5) / n as f64))
            .collect();
        let ks = weighted_ks(&sample(&xs), &d).unwrap();
        // statrs' inverse CDF round-trips to ~1e-11.
        assert!((ks - 0.5 / n as f64).abs() < 1e-9, "{ks}");
    }

    #[test]
    fn chi_square_is_zero_for_matching_shares_and_counts_intervals() {
        let d = Dist::new(Family::Normal, &[0.0, 1.0]).unwrap();
        let edges = [f64::NEG_INFINITY, 0.0, f64::INFINITY];
        // Half the weight in each bin, one row as an interval.
        let s = Sample::new(vec![
            Obs {
                value: Value::Exact(-1.0),
                weight: 1.0,
            },
            Obs {
                value: Value::Interval(0.0, f64::INFINITY),
                weight: 1.0,
            },
        ]);
        let c = binned_chi_square(&s, &d, &edges, 0).unwrap();
        assert!(c.statistic.abs() < 1e-15 && c.df == 1);
        assert!((c.p_value.unwrap() - 1.0).abs() < 1e-12);
        let bad = Sample::new(vec![Obs {
            value: Value::Interval(-1.0, 1.0),
            weight: 1.0,
        }]);
        assert!(binned_chi_square(&bad, &d, &edges, 0).is_err());
    }

    #[test]
    fn deciles_split_the_weight() {
        let xs: Vec<f64> = (0..100).map(|i| i as f64).collect();
        let e = decile_edges(&sample(&xs));
        assert_eq!(e.len(), 11);
        assert_eq!(e[1], 9.0);
    }
}
