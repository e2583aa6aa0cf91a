//! Survey-design replicate factors: the Rao–Wu rescaled bootstrap of a stratified cluster
//! sample.
//!
//! In every stratum h with n_h ≥ 2 clusters a replicate draws m_h = n_h − 1 clusters with
//! replacement; a cluster drawn r times gets the factor (n_h / m_h) · r, so that every replicate's
//! factors in a stratum sum to n_h and, for a weighted total, the replicates' variance has the
//! expectation n_h/(n_h − 1) Σ_j (y_hj − ȳ_h)² summed over strata: the with-replacement
//! linearised variance the field tables' SEs use. A stratum with a single cluster cannot be
//! resampled: its cluster keeps factor 1 in every replicate (it adds nothing, R's "certainty").
//!
//! Why the bootstrap and not a delete-one-cluster jackknife: the statistics stage is not smooth
//! in the weights (each PDF group picks its family by AIC, CPT cells fall back to a parent
//! margin below a row count, the level shares are isotonic fits), and the jackknife's variance
//! is inconsistent for such statistics where the bootstrap's is not; the bootstrap also gives
//! percentile intervals and lets the number of replicates be chosen (the jackknife's is the
//! number of clusters, 1,380 for 2005–2011).
//!
//! Replicates are drawn in order from one seeded ChaCha8 stream, so replicate r is the same in
//! a run of 200 and of 400 replicates, and a seed gives the same factors on every machine.

use chacha20::rand_core::{Rng, SeedableRng};
use chacha20::ChaCha8Rng;

/// Replicate factors of a design: `factors[r][c]` multiplies the weight of cluster `c` in
/// replicate `r`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplicateFactors {
    pub factors: Vec<Vec<f64>>,
    /// Strata with a single cluster (factor 1 throughout).
    pub lonely_strata: usize,
}

/// `replicates` Rao–Wu bootstrap replicates of clusters whose strata are `cluster_strata`
/// (stratum index per cluster), seeded by `seed`.
pub fn rao_wu(cluster_strata: &[usize], replicates: usize, seed: u64) -> ReplicateFactors {
    let n_strata = cluster_strata.iter().map(|&h| h + 1).max().unwrap_or(0);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_strata];
    for (c, &h) in cluster_strata.iter().enumerate() {
        members[h].push(c);
    }
    let lonely_strata = members.iter().filter(|m| m.len() == 1).count();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut factors = Vec::with_capacity(replicates);
    for _ in 0..replicates {
        let mut f = vec![1.0; cluster_strata.len()];
        for m in members.iter().filter(|m| m.len() >= 2) {
            let n = m.len();
            let draws = n - 1;
            let scale = n as f64 / draws as f64;
            for &c in m {
                f[c] = 0.0;
            }
            for _ in 0..draws {
                f[m[below(&mut rng, n)]] += scale;
            }
        }
        factors.push(f);
    }
    ReplicateFactors {
        factors,
        lonely_strata,
    }
}

/// A uniform draw from 0..n without modulo bias (Lemire's widening multiply with rejection).
fn below(rng: &mut ChaCha8Rng, n: usize) -> usize {
    let n = n as u64;
    let threshold = n.wrapping_neg() % n;
    loop {
        let m = u128::from(rng.next_u64()) * u128::from(n);
        if (m as u64) >= threshold {
            return (m >> 64) as usize;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two strata: 3 clusters and 4 clusters, plus a lonely one.
    fn planted() -> (Vec<usize>, Vec<f64>) {
        let strata = vec![0, 0, 0, 1, 1, 1, 1, 2];
        let totals = vec![4.0, 7.0, 1.0, 10.0, 2.0, 6.0, 3.0, 50.0];
        (strata, totals)
    }

    /// Σ_h n_h/(n_h − 1) Σ_j (y_hj − ȳ_h)², lonely strata adding nothing.
    fn closed_form(strata: &[usize], y: &[f64]) -> f64 {
        let n_strata = strata.iter().max().map_or(0, |m| m + 1);
        (0..n_strata)
            .map(|h| {
                let v: Vec<f64> = (0..y.len())
                    .filter(|&c| strata[c] == h)
                    .map(|c| y[c])
                    .collect();
                let n = v.len() as f64;
                if v.len() < 2 {
                    return 0.0;
                }
                let mean = v.iter().sum::<f64>() / n;
                n / (n - 1.0) * v.iter().map(|x| (x - mean).powi(2)).sum::<f64>()
            })
            .sum()
    }

    #[test]
    fn factors_sum_to_each_strata_size_and_lonely_clusters_keep_one() {
        let (strata, _) = planted();
        let r = rao_wu(&strata, 50, 3);
        assert_eq!(r.lonely_strata, 1);
        for f in &r.factors {
            assert!((f[0] + f[1] + f[2] - 3.0).abs() < 1e-12);
            assert!((f[3..7].iter().sum::<f64>() - 4.0).abs() < 1e-12);
            assert_eq!(f[7], 1.0);
            // factors are multiples of n/(n-1)
            for &x in &f[0..3] {
                assert!(((x / 1.5) - (x / 1.5).round()).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn replicate_variance_of_a_total_matches_the_closed_form() {
        let (strata, y) = planted();
        let want = closed_form(&strata, &y);
        let reps = 40_000;
        let r = rao_wu(&strata, reps, 11);
        let t: Vec<f64> = r
            .factors
            .iter()
            .map(|f| f.iter().zip(&y).map(|(a, b)| a * b).sum())
            .collect();
        let full: f64 = y.iter().sum();
        // the replicates centre on the full-sample total
        let mean = t.iter().sum::<f64>() / reps as f64;
        let v = t.iter().map(|x| (x - full).powi(2)).sum::<f64>() / reps as f64;
        // Monte Carlo SE of a variance from `reps` draws: sd of (t - full)^2 / sqrt(reps).
        let m4 = t.iter().map(|x| (x - full).powi(4)).sum::<f64>() / reps as f64;
        let mc_se = ((m4 - v * v) / reps as f64).sqrt();
        assert!(
            (v - want).abs() < 4.0 * mc_se,
            "{v} vs {want} (mc se {mc_se})"
        );
        assert!((mean - full).abs() < 4.0 * (want / reps as f64).sqrt());
        // and the closed form itself, by hand: stratum 0 mean 4, Σ dev² = 0+9+9 = 18 → 27;
        // stratum 1 mean 5.25, Σ dev² = 22.5625+10.5625+0.5625+5.0625 = 38.75 → 51.6667.
        assert!((want - (27.0 + 38.75 * 4.0 / 3.0)).abs() < 1e-9);
    }

    #[test]
    fn a_seed_gives_the_same_replicates_and_more_replicates_extend_them() {
        let (strata, _) = planted();
        let a = rao_wu(&strata, 20, 99);
        let b = rao_wu(&strata, 40, 99);
        assert_eq!(a.factors[..], b.factors[..20]);
        assert_ne!(rao_wu(&strata, 20, 100).factors, a.factors);
    }

    #[test]
    fn draws_below_n_are_uniform() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[below(&mut rng, 5)] += 1;
        }
        for c in counts {
            // binomial(50000, 0.2): sd ≈ 89
            assert!((c as f64 - 10_000.0).abs() < 450.0, "{counts:?}");
        }
    }
}
