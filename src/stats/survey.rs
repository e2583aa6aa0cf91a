//! Design-based variance of weighted ratios (domain shares): Taylor linearisation of the ratio
//! estimator R̂ = Σ wᵢyᵢ / Σ wᵢxᵢ with primary sampling units as with-replacement clusters in
//! strata, and t intervals with df = clusters − strata.
//!
//! Linearised values zᵢ = wᵢ (yᵢ − R̂ xᵢ) / X̂ are totalled per cluster, z_hc (cluster c of
//! stratum h); then v(R̂) = Σ_h n_h/(n_h − 1) Σ_c (z_hc − z̄_h)² over every stratum h of the
//! design with n_h clusters (a domain's estimate counts the clusters where it has no rows as
//! zeros, as domain estimation requires). A stratum with a single cluster has no spread of its
//! own: [`LonelyPsu`] says what it adds. This is R `survey`'s `svydesign(ids = ~cluster, strata
//! = ~stratum, weights = ~w, nest = TRUE)` with `svymean` / `svyratio` (Taylor linearisation,
//! the "ultimate cluster" variance), and which strata and clusters a sample has is
//! [`VarianceStrata`] (`super::input::Occupants` builds them).

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// The strata of the design-based variance (`[validation] variance_strata`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VarianceStrata {
    /// Strata accident year × OA.STRATIF (the case stratum), clusters the PSU's part in each
    /// stratum, (year, STRATIF, PSU): R's `strata = ~stratum, nest = TRUE` with cluster =
    /// (year, PSU). Rows of unknown STRATIF form a stratum of their own in each year.
    #[default]
    YearStratif,
    /// One stratum, (year, PSU) clusters: the design before strata were read.
    None,
}

impl VarianceStrata {
    pub fn as_str(self) -> &'static str {
        match self {
            VarianceStrata::YearStratif => "year_stratif",
            VarianceStrata::None => "none",
        }
    }
}

/// What a stratum with a single cluster adds to the variance (R's `options(survey.lonely.psu)`;
/// R's default, `"fail"`, stops instead, which no run over any set of years may do).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LonelyPsu {
    /// Its cluster total's square z²: its deviation from the grand mean of the cluster totals,
    /// which is zero for a linearised ratio (R's `"adjust"`).
    #[default]
    Adjust,
    /// Nothing, as a unit taken with certainty (R's `"certainty"`; `"remove"` gives the same
    /// variance).
    Certainty,
}

impl LonelyPsu {
    pub fn as_str(self) -> &'static str {
        match self {
            LonelyPsu::Adjust => "adjust",
            LonelyPsu::Certainty => "certainty",
        }
    }
}

/// The strata of a sample's clusters: the stratum of each cluster index, `n` strata in all.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Strata {
    pub(crate) of_cluster: Vec<usize>,
    pub(crate) n: usize,
    pub(crate) lonely: LonelyPsu,
    /// Whether the ratios carry their linearised SEs; a survey replicate's tables need only the
    /// estimates (its spread comes from the replicates), so it skips them.
    pub(crate) variances: bool,
}

impl Strata {
    /// `n_clusters` clusters in one stratum (the unstratified design).
    #[cfg(test)]
    pub(crate) fn single(n_clusters: usize) -> Strata {
        Strata {
            of_cluster: vec![0; n_clusters],
            n: usize::from(n_clusters > 0),
            lonely: LonelyPsu::Adjust,
            variances: true,
        }
    }

    pub(crate) fn n_clusters(&self) -> usize {
        self.of_cluster.len()
    }

    /// Clusters per stratum.
    pub(crate) fn sizes(&self) -> Vec<usize> {
        let mut n = vec![0usize; self.n];
        for &s in &self.of_cluster {
            n[s] += 1;
        }
        n
    }

    /// Degrees of freedom of the t intervals: clusters − strata (R `survey`'s `degf` of the
    /// whole design).
    pub(crate) fn df(&self) -> usize {
        self.n_clusters().saturating_sub(self.n)
    }

    /// Σ_h n_h/(n_h − 1) Σ_c (z_hc − z̄_h)² of per-cluster totals `zc` (single-cluster strata by
    /// [`LonelyPsu`]); `None` with fewer than two clusters.
    pub(crate) fn variance(&self, zc: &[f64]) -> Option<f64> {
        if zc.len() < 2 {
            return None;
        }
        let (mut count, mut sum) = (vec![0usize; self.n], vec![0.0; self.n]);
        for (z, &s) in zc.iter().zip(&self.of_cluster) {
            count[s] += 1;
            sum[s] += z;
        }
        let mean: Vec<f64> = sum
            .iter()
            .zip(&count)
            .map(|(s, &k)| s / k.max(1) as f64)
            .collect();
        let (mut ss, mut lonely) = (vec![0.0; self.n], vec![0.0; self.n]);
        for (z, &s) in zc.iter().zip(&self.of_cluster) {
            ss[s] += (z - mean[s]).powi(2);
            lonely[s] = z * z;
        }
        let mut v = 0.0;
        for h in 0..self.n {
            let k = count[h] as f64;
            v += match count[h] {
                0 => 0.0,
                1 => match self.lonely {
                    LonelyPsu::Adjust => lonely[h],
                    LonelyPsu::Certainty => 0.0,
                },
                _ => k / (k - 1.0) * ss[h],
            };
        }
        Some(v)
    }
}

/// The design of a sample: each row's cluster index and weight, and the clusters' strata.
#[derive(Debug, Clone)]
pub(crate) struct Design<'a> {
    pub(crate) cluster: &'a [usize],
    pub(crate) weight: &'a [f64],
    pub(crate) strata: &'a Strata,
}

/// Some rows of a design, in their order, with the design's strata: what a domain's estimates
/// read. A row outside the domain adds exactly 0 to every sum and cluster total of its
/// estimates, so they come out of its rows alone to the bit, at the cost of its own rows
/// instead of the sample's. (Visiting only the domain's clusters in the variance as well was
/// measured: finding them cost more than the pass over every cluster it saves.)
pub(crate) struct RowSubset<'a> {
    cluster: Vec<usize>,
    weight: Vec<f64>,
    strata: &'a Strata,
}

impl RowSubset<'_> {
    pub(crate) fn design(&self) -> Design<'_> {
        Design {
            cluster: &self.cluster,
            weight: &self.weight,
            strata: self.strata,
        }
    }
}

impl<'a> Design<'a> {
    /// The rows `rows` (indices into this design, ascending) of the design.
    pub(crate) fn subset(&self, rows: &[usize]) -> RowSubset<'a> {
        RowSubset {
            cluster: rows.iter().map(|&i| self.cluster[i]).collect(),
            weight: rows.iter().map(|&i| self.weight[i]).collect(),
            strata: self.strata,
        }
    }
}

/// A ratio with its design-based standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Ratio {
    pub(crate) estimate: f64,
    /// `None` with fewer than two clusters or an empty denominator.
    pub(crate) se: Option<f64>,
    /// Degrees of freedom of the t interval (clusters − strata); 0: no interval.
    pub(crate) df: usize,
}

/// The two-sided `level` quantile of Student's t with `df` degrees of freedom. Every cell of a
/// design shares its df, and a field table asks thousands of times, so the last answer of each
/// thread is kept (the inverse CDF is an iterative search, dearer than the table's sums).
fn t_quantile(df: usize, level: f64) -> Option<f64> {
    thread_local! {
        static LAST: std::cell::Cell<Option<(usize, u64, f64)>> = const { std::cell::Cell::new(None) };
    }
    if let Some((d, l, t)) = LAST.get() {
        if d == df && l == level.to_bits() {
            return Some(t);
        }
    }
    let t = StudentsT::new(0.0, 1.0, df as f64)
        .ok()?
        .inverse_cdf(0.5 + level / 2.0);
    LAST.set(Some((df, level.to_bits(), t)));
    Some(t)
}

impl Ratio {
    /// Two-sided t interval at `level`, clipped to [0, 1] (the ratios here are shares).
    pub(crate) fn interval(&self, level: f64) -> Option<(f64, f64)> {
        let se = self.se?;
        let t = t_quantile(self.df, level)?;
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
        let df = self.strata.df();
        if tx <= 0.0 {
            return Ratio {
                estimate: f64::NAN,
                se: None,
                df,
            };
        }
        let r = ty / tx;
        if !self.strata.variances {
            return Ratio {
                estimate: r,
                se: None,
                df,
            };
        }
        let mut zc = vec![0.0; self.strata.n_clusters()];
        for (((c, w), yi), xi) in self.cluster.iter().zip(self.weight).zip(y).zip(x) {
            zc[*c] += w * (yi - r * xi) / tx;
        }
        let se = self.strata.variance(&zc).map(f64::sqrt);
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
        let t = t_quantile(self.df, level)?;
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
        let df = self.strata.df();
        if !(ya > 0.0 && xa > 0.0 && yb > 0.0 && xb > 0.0) {
            return ShareRatio {
                estimate: f64::NAN,
                se_log: None,
                df,
            };
        }
        let (ra, rb) = (ya / xa, yb / xb);
        if !self.strata.variances {
            return ShareRatio {
                estimate: ra / rb,
                se_log: None,
                df,
            };
        }
        let mut zc = vec![0.0; self.strata.n_clusters()];
        for i in 0..self.weight.len() {
            let w = self.weight[i];
            zc[self.cluster[i]] +=
                w * (a[i] * (y[i] - ra) / (xa * ra) - b[i] * (y[i] - rb) / (xb * rb));
        }
        let se_log = self.strata.variance(&zc).map(f64::sqrt);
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
            let strata = Strata::single(n);
            let d = Design {
                cluster: &cl,
                weight: &w,
                strata: &strata,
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
        let strata = Strata::single(3);
        let d = Design {
            cluster: &cluster,
            weight: &weight,
            strata: &strata,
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
            let strata = Strata::single(n);
            let d = Design {
                cluster: &cl,
                weight: &w,
                strata: &strata,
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

    /// Five clusters in two strata, A = {c0, c1, c2} and B = {c3, c4}, one row each (x = 1):
    /// (w, y) = (2, 1), (2, 0), (1, 1) | (3, 0), (2, 1). X̂ = 10, R̂ = 1/2, z_c = w(y − R̂)/X̂ =
    /// 1/10, −1/10, 1/20 | −3/20, 1/10. A: z̄ = 1/60, Σ(z − z̄)² = (25 + 49 + 4)/3600, × 3/2 =
    /// 117/3600 = 0.0325; B: z̄ = −1/40, Σ(z − z̄)² = 2/64, × 2/1 = 0.0625. v = 0.095, df = 5 − 2.
    /// One stratum instead: z̄ = 0, Σz² = 0.055, × 5/4 = 0.06875 (strata can raise the SE).
    #[test]
    fn planted_two_stratum_design_has_its_closed_form_variance() {
        let cluster = [0, 1, 2, 3, 4];
        let weight = [2.0, 2.0, 1.0, 3.0, 2.0];
        let y = [1.0, 0.0, 1.0, 0.0, 1.0];
        let x = [1.0; 5];
        let strata = Strata {
            of_cluster: vec![0, 0, 0, 1, 1],
            n: 2,
            lonely: LonelyPsu::Adjust,
            variances: true,
        };
        let d = Design {
            cluster: &cluster,
            weight: &weight,
            strata: &strata,
        };
        let r = d.ratio(&y, &x);
        assert!((r.estimate - 0.5).abs() < 1e-15);
        assert!(
            (r.se.unwrap() - 0.095f64.sqrt()).abs() < 1e-12,
            "{:?}",
            r.se
        );
        assert_eq!(r.df, 3);
        let one = Strata::single(5);
        let u = Design {
            strata: &one,
            ..d.clone()
        }
        .ratio(&y, &x);
        assert!(
            (u.se.unwrap() - 0.06875f64.sqrt()).abs() < 1e-12,
            "{:?}",
            u.se
        );
        assert_eq!(u.df, 4);

        // A replicate's design keeps the estimates and degrees of freedom but no SEs.
        let lean = Strata {
            variances: false,
            ..strata.clone()
        };
        let e = Design {
            strata: &lean,
            ..d.clone()
        };
        let (a, b) = ([1.0, 1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 1.0]);
        let (re, sr) = (e.ratio(&y, &x), e.share_ratio(&y, &a, &b));
        assert_eq!((re.estimate, re.se, re.df), (r.estimate, None, r.df));
        let full = d.share_ratio(&y, &a, &b);
        assert!(full.se_log.is_some());
        assert_eq!((sr.estimate, sr.se_log), (full.estimate, None));
    }

    /// The same clusters with B split into two single-cluster strata {c3}, {c4}: `adjust` adds
    /// each one's z² (its deviation from the grand mean, 0), `certainty` nothing.
    #[test]
    fn single_cluster_strata_follow_the_lonely_psu_rule() {
        let cluster = [0, 1, 2, 3, 4];
        let weight = [2.0, 2.0, 1.0, 3.0, 2.0];
        let y = [1.0, 0.0, 1.0, 0.0, 1.0];
        let x = [1.0; 5];
        let se = |lonely| {
            let strata = Strata {
                of_cluster: vec![0, 0, 0, 1, 2],
                n: 3,
                lonely,
                variances: true,
            };
            let r = Design {
                cluster: &cluster,
                weight: &weight,
                strata: &strata,
            }
            .ratio(&y, &x);
            assert_eq!(r.df, 2);
            r.se.unwrap()
        };
        // 0.0325 + (3/20)² + (1/10)²
        assert!((se(LonelyPsu::Adjust) - 0.065f64.sqrt()).abs() < 1e-12);
        assert!((se(LonelyPsu::Certainty) - 0.0325f64.sqrt()).abs() < 1e-12);
        // Every stratum a single cluster: an SE (adjust) but no t interval (df 0).
        let strata = Strata {
            of_cluster: vec![0, 1, 2, 3, 4],
            n: 5,
            lonely: LonelyPsu::Adjust,
            variances: true,
        };
        let r = Design {
            cluster: &cluster,
            weight: &weight,
            strata: &strata,
        }
        .ratio(&y, &x);
        assert!((r.se.unwrap() - 0.055f64.sqrt()).abs() < 1e-12);
        assert_eq!(r.df, 0);
        assert!(r.interval(0.95).is_none());
    }

    /// The estimator as it was before strata (one stratum over every cluster), kept verbatim
    /// as the reference: `Strata::single` must give its numbers to the last bit.
    fn unstratified_reference(cluster: &[usize], n: usize, zi: &[f64]) -> f64 {
        let mut zc = vec![0.0; n];
        for (c, z) in cluster.iter().zip(zi) {
            zc[*c] += z;
        }
        let nf = n as f64;
        let mean = zc.iter().sum::<f64>() / nf;
        let ss: f64 = zc.iter().map(|z| (z - mean).powi(2)).sum();
        (nf / (nf - 1.0) * ss).sqrt()
    }

    /// A domain's ratio from its own rows: the whole design's estimate and SE to the bit, in
    /// designs with lonely strata and clusters the domain never reaches, under either
    /// lonely-PSU rule.
    #[test]
    fn a_subset_gives_the_whole_designs_ratio() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for round in 0..300 {
            let n_strata = rng.random_range(1..12);
            let n_clusters = rng.random_range(n_strata.max(2)..60);
            // every stratum has a cluster; some have one alone
            let of_cluster: Vec<usize> = (0..n_clusters)
                .map(|c| {
                    if c < n_strata {
                        c
                    } else {
                        rng.random_range(0..n_strata)
                    }
                })
                .collect();
            let lonely = if round % 2 == 0 {
                LonelyPsu::Adjust
            } else {
                LonelyPsu::Certainty
            };
            let strata = Strata {
                of_cluster,
                n: n_strata,
                lonely,
                variances: true,
            };
            let rows = rng.random_range(n_clusters..8 * n_clusters);
            let cluster: Vec<usize> = (0..rows).map(|_| rng.random_range(0..n_clusters)).collect();
            let weight: Vec<f64> = (0..rows).map(|_| rng.random_range(0.5..900.0)).collect();
            let d = Design {
                cluster: &cluster,
                weight: &weight,
                strata: &strata,
            };
            let share = rng.random_range(0.05..1.0);
            let members: Vec<usize> = (0..rows).filter(|_| rng.random::<f64>() < share).collect();
            let inside = |i: usize| members.binary_search(&i).is_ok();
            let mut flag = |p: f64| f64::from(u8::from(rng.random::<f64>() < p));
            let known: Vec<f64> = (0..rows).map(|_| flag(0.9)).collect();
            let event: Vec<f64> = (0..rows).map(|i| known[i] * flag(0.3)).collect();
            // the whole design, rows outside the domain at zero
            let x: Vec<f64> = (0..rows)
                .map(|i| if inside(i) { known[i] } else { 0.0 })
                .collect();
            let y: Vec<f64> = (0..rows)
                .map(|i| if inside(i) { event[i] } else { 0.0 })
                .collect();
            let whole = d.ratio(&y, &x);
            let sub = d.subset(&members);
            let xs: Vec<f64> = members.iter().map(|&i| known[i]).collect();
            let ys: Vec<f64> = members.iter().map(|&i| event[i]).collect();
            let part = sub.design().ratio(&ys, &xs);
            assert_eq!(part.df, whole.df);
            if whole.estimate.is_nan() {
                assert!(part.estimate.is_nan() && part.se.is_none());
                continue;
            }
            assert_eq!(part.estimate.to_bits(), whole.estimate.to_bits());
            assert_eq!(
                part.se.map(f64::to_bits),
                whole.se.map(f64::to_bits),
                "round {round}"
            );
        }
    }

    #[test]
    fn one_stratum_reproduces_the_unstratified_estimator_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200 {
            let n = rng.random_range(2..40);
            let rows = rng.random_range(n..6 * n);
            let cl: Vec<usize> = (0..rows)
                .map(|i| if i < n { i } else { rng.random_range(0..n) })
                .collect();
            let w: Vec<f64> = (0..rows).map(|_| rng.random_range(0.5..500.0)).collect();
            let y: Vec<f64> = (0..rows)
                .map(|_| f64::from(u8::from(rng.random::<f64>() < 0.3)))
                .collect();
            let a: Vec<f64> = (0..rows)
                .map(|_| f64::from(u8::from(rng.random::<f64>() < 0.4)))
                .collect();
            let b: Vec<f64> = a.iter().map(|a| 1.0 - a).collect();
            let x = vec![1.0; rows];
            let strata = Strata::single(n);
            let d = Design {
                cluster: &cl,
                weight: &w,
                strata: &strata,
            };
            let r = d.ratio(&y, &x);
            let tx: f64 = w.iter().sum();
            let zi: Vec<f64> = (0..rows)
                .map(|i| w[i] * (y[i] - r.estimate * x[i]) / tx)
                .collect();
            assert_eq!(r.se, Some(unstratified_reference(&cl, n, &zi)));
            assert_eq!(r.df, n - 1);
            let s = d.share_ratio(&y, &a, &b);
            if let Some(se) = s.se_log {
                let (mut ya, mut xa, mut yb, mut xb) = (0.0, 0.0, 0.0, 0.0);
                for i in 0..rows {
                    ya += w[i] * y[i] * a[i];
                    xa += w[i] * a[i];
                    yb += w[i] * y[i] * b[i];
                    xb += w[i] * b[i];
                }
                let (ra, rb) = (ya / xa, yb / xb);
                let zi: Vec<f64> = (0..rows)
                    .map(|i| {
                        w[i] * (a[i] * (y[i] - ra) / (xa * ra) - b[i] * (y[i] - rb) / (xb * rb))
                    })
                    .collect();
                assert_eq!(se, unstratified_reference(&cl, n, &zi));
            }
        }
    }

    /// A planted stratified population: two strata of clusters with very different shares,
    /// n_h clusters drawn with replacement in each. The spread of R̂ over many samples is the
    /// true SE; the stratified linearised SE matches it, while one stratum over the same
    /// clusters counts the between-strata difference as sampling noise and overstates it.
    #[test]
    fn planted_stratified_design_matches_the_monte_carlo_se() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let strata_pop: Vec<Vec<Vec<f64>>> = [(0.02, 0.12), (0.3, 0.5)]
            .iter()
            .map(|&(lo, hi)| {
                (0..200)
                    .map(|_| {
                        let p: f64 = rng.random_range(lo..hi);
                        (0..rng.random_range(5..30))
                            .map(|_| f64::from(u8::from(rng.random::<f64>() < p)))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let n_h = [12usize, 8];
        let reps = 3000;
        let (mut est, mut ses, mut flat) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..reps {
            let (mut cl, mut w, mut y, mut of_cluster) = (vec![], vec![], vec![], vec![]);
            for (h, pop) in strata_pop.iter().enumerate() {
                for _ in 0..n_h[h] {
                    let c = of_cluster.len();
                    of_cluster.push(h);
                    for &v in &pop[rng.random_range(0..pop.len())] {
                        cl.push(c);
                        w.push(pop.len() as f64 / n_h[h] as f64);
                        y.push(v);
                    }
                }
            }
            let x = vec![1.0; y.len()];
            let strata = Strata {
                of_cluster,
                n: 2,
                lonely: LonelyPsu::Adjust,
                variances: true,
            };
            let d = Design {
                cluster: &cl,
                weight: &w,
                strata: &strata,
            };
            let r = d.ratio(&y, &x);
            est.push(r.estimate);
            ses.push(r.se.unwrap());
            let one = Strata::single(strata.n_clusters());
            flat.push(Design { strata: &one, ..d }.ratio(&y, &x).se.unwrap());
        }
        let k = reps as f64;
        let mean = est.iter().sum::<f64>() / k;
        let mc = (est.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
        let lin = ses.iter().sum::<f64>() / k;
        let one = flat.iter().sum::<f64>() / k;
        assert!((lin / mc - 1.0).abs() < 0.08, "stratified {lin} vs MC {mc}");
        assert!(one > 1.3 * mc, "one stratum {one} vs MC {mc}");
    }

    #[test]
    fn fewer_than_two_clusters_has_no_se() {
        let strata = Strata::single(1);
        let d = Design {
            cluster: &[0, 0],
            weight: &[1.0, 1.0],
            strata: &strata,
        };
        assert!(d.ratio(&[1.0, 0.0], &[1.0, 1.0]).se.is_none());
        assert!(d.ratio(&[0.0, 0.0], &[0.0, 0.0]).estimate.is_nan());
    }
}
