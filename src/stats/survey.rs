//! Design-based variance of weighted ratios (domain shares): Taylor linearisation of the ratio
//! estimator R̂ = Σ wᵢyᵢ / Σ wᵢxᵢ with primary sampling units as with-replacement clusters in a
//! single stratum (NASS CDS tables carry no strata), and t intervals with df = clusters − 1.
//!
//! Linearised values zᵢ = wᵢ (yᵢ − R̂ xᵢ) / X̂ are totalled per cluster, zc; then
//! v(R̂) = n/(n − 1) Σ_c (zc − z̄)², over all n clusters of the design (a domain's estimate counts
//! the clusters where it has no rows as zeros, as domain estimation requires).

use statrs::distribution::{ContinuousCDF, StudentsT};

/// The clusters of a sample: one index per row, `n` clusters in all.
#[derive(Debug, Clone)]
pub(crate) struct Design<'a> {
    pub(crate) cluster: &'a [usize],
    pub(crate) weight: &'a [f64],
    pub(crate) n_clusters: usize,
}

/// A ratio with its design-based standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Ratio {
    pub(crate) estimate: f64,
    /// `None` with fewer than two clusters or an empty denominator.
    pub(crate) se: Option<f64>,
    pub(crate) df: usize,
}

impl Ratio {
    /// Two-sided t interval at `level`, clipped to [0, 1] (the ratios here are shares).
    pub(crate) fn interval(&self, level: f64) -> Option<(f64, f64)> {
        let se = self.se?;
        let t = StudentsT::new(0.0, 1.0, self.df as f64)
            .ok()?
            .inverse_cdf(0.5 + level / 2.0);
        Some((
            (self.estimate - t * se).max(0.0),
            (self.estimate + t * se).min(1.0),
        ))
    }
}

impl Design<'_> {
    /// R̂ = Σ w y / Σ w x with its linearised variance; `y`, `x` are per-row values.
    pub(crate) fn ratio(&self, y: &[f64], x: &[f64]) -> Ratio {
        let (mut ty, mut tx) = (0.0, 0.0);
        for ((w, yi), xi) in self.weight.iter().zip(y).zip(x) {
            ty += w * yi;
            tx += w * xi;
        }
        let df = self.n_clusters.saturating_sub(1);
        if tx <= 0.0 {
            return Ratio {
                estimate: f64::NAN,
                se: None,
                df,
            };
        }
        let r = ty / tx;
        let mut zc = vec![0.0; self.n_clusters];
        for (((c, w), yi), xi) in self.cluster.iter().zip(self.weight).zip(y).zip(x) {
            zc[*c] += w * (yi - r * xi) / tx;
        }
        let n = self.n_clusters as f64;
        let se = (self.n_clusters >= 2).then(|| {
            let mean = zc.iter().sum::<f64>() / n;
            let ss: f64 = zc.iter().map(|z| (z - mean).powi(2)).sum();
            (n / (n - 1.0) * ss).sqrt()
        });
        Ratio {
            estimate: r,
            se,
            df,
        }
    }
}

/// A ratio of two domain shares, R = (Σ w y a / Σ w a) / (Σ w y b / Σ w b), with the
/// design-based SE of ln R: both shares come from the same clusters, so their covariance
/// enters (a PSU with many unbelted serious injuries often has belted ones too).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ShareRatio {
    pub(crate) estimate: f64,
    /// SE of ln R; `None` with fewer than two clusters or an empty share.
    pub(crate) se_log: Option<f64>,
    pub(crate) df: usize,
}

impl ShareRatio {
    /// Two-sided t interval at `level` on the log scale, back-transformed.
    pub(crate) fn interval(&self, level: f64) -> Option<(f64, f64)> {
        let se = self.se_log?;
        let t = StudentsT::new(0.0, 1.0, self.df as f64)
            .ok()?
            .inverse_cdf(0.5 + level / 2.0);
        Some((
            self.estimate * (-t * se).exp(),
            self.estimate * (t * se).exp(),
        ))
    }
}

impl Design<'_> {
    /// The ratio of the share of `y` among rows with `a` to its share among rows with `b` (`y`,
    /// `a`, `b` per-row 0/1 values). ln R = ln Ŷa − ln X̂a − ln Ŷb + ln X̂b is linearised:
    /// zᵢ = wᵢ [aᵢ(yᵢ − Ra)/(X̂a Ra) − bᵢ(yᵢ − Rb)/(X̂b Rb)], totalled per cluster.
    pub(crate) fn share_ratio(&self, y: &[f64], a: &[f64], b: &[f64]) -> ShareRatio {
        let (mut ya, mut xa, mut yb, mut xb) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..self.weight.len() {
            let w = self.weight[i];
            ya += w * y[i] * a[i];
            xa += w * a[i];
            yb += w * y[i] * b[i];
            xb += w * b[i];
        }
        let df = self.n_clusters.saturating_sub(1);
        if !(ya > 0.0 && xa > 0.0 && yb > 0.0 && xb > 0.0) {
            return ShareRatio {
                estimate: f64::NAN,
                se_log: None,
                df,
            };
        }
        let (ra, rb) = (ya / xa, yb / xb);
        let mut zc = vec![0.0; self.n_clusters];
        for i in 0..self.weight.len() {
            let w = self.weight[i];
            zc[self.cluster[i]] +=
                w * (a[i] * (y[i] - ra) / (xa * ra) - b[i] * (y[i] - rb) / (xb * rb));
        }
        let n = self.n_clusters as f64;
        let se_log = (self.n_clusters >= 2).then(|| {
            let mean = zc.iter().sum::<f64>() / n;
            let ss: f64 = zc.iter().map(|z| (z - mean).powi(2)).sum();
            (n / (n - 1.0) * ss).sqrt()
        });
        ShareRatio {
            estimate: ra / rb,
            se_log,
            df,
        }
    }
}

/// The naive (simple random sample of rows) SE of a share p from m rows, for comparison.
pub fn naive_se(p: f64, rows: usize) -> f64 {
    (p * (1.0 - p) / rows as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Planted clusters where belted and unbelted risks rise and fall together (a PSU of
    /// severe crashes): the spread of ln R̂ over many cluster samples is the true SE, which the
    /// mean linearised SE must match; treating the two shares as independent overstates it.
    #[test]
    fn share_ratio_se_matches_the_monte_carlo_spread_of_ln_r() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let m = 300;
        // (y, unbelted) rows per cluster; unbelted risk 4× the belted, both scaled per cluster
        let pop: Vec<Vec<(f64, f64)>> = (0..m)
            .map(|_| {
                let severity: f64 = rng.random_range(0.3..1.7);
                let size = rng.random_range(10..40);
                (0..size)
                    .map(|_| {
                        let unbelted = rng.random::<f64>() < 0.2;
                        let p = severity * if unbelted { 0.2 } else { 0.05 };
                        (
                            f64::from(u8::from(rng.random::<f64>() < p)),
                            f64::from(u8::from(unbelted)),
                        )
                    })
                    .collect()
            })
            .collect();
        let n = 60;
        let reps = 2000;
        let (mut logs, mut ses, mut indep) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..reps {
            let (mut cl, mut w, mut y, mut a, mut b) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for c in 0..n {
                let k = rng.random_range(0..m);
                for &(yi, u) in &pop[k] {
                    cl.push(c);
                    w.push(m as f64 / n as f64);
                    y.push(yi);
                    a.push(u);
                    b.push(1.0 - u);
                }
            }
            let d = Design {
                cluster: &cl,
                weight: &w,
                n_clusters: n,
            };
            let r = d.share_ratio(&y, &a, &b);
            let Some(se) = r.se_log else { continue };
            logs.push(r.estimate.ln());
            ses.push(se);
            // the two shares' own SEs, combined as if independent
            let ya: Vec<f64> = y.iter().zip(&a).map(|(y, a)| y * a).collect();
            let yb: Vec<f64> = y.iter().zip(&b).map(|(y, b)| y * b).collect();
            let (sa, sb) = (d.ratio(&ya, &a), d.ratio(&yb, &b));
            indep.push(
                ((sa.se.unwrap() / sa.estimate).powi(2) + (sb.se.unwrap() / sb.estimate).powi(2))
                    .sqrt(),
            );
        }
        let k = logs.len() as f64;
        let mean = logs.iter().sum::<f64>() / k;
        let mc = (logs.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
        let lin = ses.iter().sum::<f64>() / k;
        let ind = indep.iter().sum::<f64>() / k;
        assert!(
            (lin / mc - 1.0).abs() < 0.1,
            "linearised {lin} vs Monte Carlo {mc}"
        );
        assert!(ind > 1.1 * lin, "independent {ind} vs linearised {lin}");
        // and the estimate is the ratio of the two weighted shares, near the planted 4
        assert!((mean.exp() - 4.0).abs() < 0.4, "{}", mean.exp());
    }

    #[test]
    fn hand_worked_three_cluster_example() {
        // Clusters: {y=1,x=1 w=2; y=0,x=1 w=2}, {y=1,x=1 w=1}, {y=0,x=1 w=3}.
        let cluster = [0, 0, 1, 2];
        let weight = [2.0, 2.0, 1.0, 3.0];
        let y = [1.0, 0.0, 1.0, 0.0];
        let x = [1.0; 4];
        let d = Design {
            cluster: &cluster,
            weight: &weight,
            n_clusters: 3,
        };
        let r = d.ratio(&y, &x);
        // R = 3/8; z_c = Σ w (y − R)/8: c0 = (2·5/8 − 2·3/8)/8 = 1/16, c1 = (5/8)/8 = 5/64,
        // c2 = −3·(3/8)/8 = −9/64; mean 0; v = 3/2 · (16 + 25 + 81)/4096.
        assert!((r.estimate - 0.375).abs() < 1e-15);
        let v: f64 = 1.5 * (16.0 + 25.0 + 81.0) / 4096.0;
        assert!((r.se.unwrap() - v.sqrt()).abs() < 1e-15);
        assert_eq!(r.df, 2);
        let (lo, hi) = r.interval(0.95).unwrap();
        // t_{2, 0.975} = 4.302652729911275.
        assert!((hi - (0.375 + 4.302652729911275 * v.sqrt()).min(1.0)).abs() < 1e-9);
        assert_eq!(lo, 0.0);
    }

    /// A planted two-stage population: M clusters whose shares vary (intra-cluster correlation).
    /// Sampling n clusters with replacement, weights M/n · (cluster size / rows taken = 1): the
    /// spread of R̂ over many samples is the true SE, which the mean linearised SE must match,
    /// while the naive row-level SE is far too small.
    #[test]
    fn planted_cluster_design_matches_the_monte_carlo_se_and_not_the_naive_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let m = 400;
        let pop: Vec<Vec<f64>> = (0..m)
            .map(|_| {
                let p: f64 = rng.random_range(0.0..0.6);
                let size = rng.random_range(5..40);
                (0..size)
                    .map(|_| f64::from(u8::from(rng.random::<f64>() < p)))
                    .collect()
            })
            .collect();
        let true_r =
            pop.iter().flatten().sum::<f64>() / pop.iter().map(Vec::len).sum::<usize>() as f64;
        let n = 30;
        let reps = 3000;
        let (mut est, mut ses, mut naive) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..reps {
            let (mut cl, mut w, mut y) = (Vec::new(), Vec::new(), Vec::new());
            for c in 0..n {
                let k = rng.random_range(0..m);
                for &v in &pop[k] {
                    cl.push(c);
                    w.push(m as f64 / n as f64);
                    y.push(v);
                }
            }
            let x = vec![1.0; y.len()];
            let d = Design {
                cluster: &cl,
                weight: &w,
                n_clusters: n,
            };
            let r = d.ratio(&y, &x);
            est.push(r.estimate);
            ses.push(r.se.unwrap());
            naive.push(naive_se(r.estimate, y.len()));
        }
        let mean = est.iter().sum::<f64>() / reps as f64;
        let mc_se =
            (est.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (reps - 1) as f64).sqrt();
        let mean_se = ses.iter().sum::<f64>() / reps as f64;
        let mean_naive = naive.iter().sum::<f64>() / reps as f64;
        // Ratio estimator bias is O(1/n); the linearised SE is within a few % of the truth.
        assert!(
            (mean - true_r).abs() < 0.2 * mc_se,
            "mean {mean} vs {true_r}"
        );
        assert!(
            (mean_se / mc_se - 1.0).abs() < 0.08,
            "linearised {mean_se} vs MC {mc_se}"
        );
        assert!(mean_naive < 0.6 * mc_se, "naive {mean_naive} vs MC {mc_se}");
        // 95% t intervals cover the planted share about 95% of the time.
        let cover = est
            .iter()
            .zip(&ses)
            .filter(|(e, s)| {
                let r = Ratio {
                    estimate: **e,
                    se: Some(**s),
                    df: n - 1,
                };
                let (lo, hi) = r.interval(0.95).unwrap();
                lo <= true_r && true_r <= hi
            })
            .count() as f64
            / reps as f64;
        assert!((cover - 0.95).abs() < 0.025, "coverage {cover}");
    }

    #[test]
    fn fewer_than_two_clusters_has_no_se() {
        let d = Design {
            cluster: &[0, 0],
            weight: &[1.0, 1.0],
            n_clusters: 1,
        };
        assert!(d.ratio(&[1.0, 0.0], &[1.0, 1.0]).se.is_none());
        assert!(d.ratio(&[0.0, 0.0], &[0.0, 0.0]).estimate.is_nan());
    }
}
