//! The optimum's replicate interval: re-optimised per replicate.
//!
//! Every evaluated point (grid and path) keeps its per-case vectors, so a replicate's curve is
//! the same points re-scored with that replicate's case weights ([`super::objective`]) — no
//! simulation. Its optimum is the minimum of a least-squares quadratic (a parabola in 1-D, a
//! surface in 2-D) over the designs within a grid step of its lowest point
//! ([`super::search::fitted_minimum`]); a replicate whose fit is not convex refuses the
//! interval with an error naming it. The interval is the percentile
//! interval of the replicate optima, and of the objective at each replicate's own optimum: the
//! (1 − c)/2 and (1 + c)/2 quantiles (type 7), as for bootstrap replicates. The replicate
//! weights are used as given: a pipeline whose `[harm.weights]` adjusts the case weights must
//! pass replicates adjusted the same way.

use polars::prelude::DataFrame;

use super::objective::{CaseVectors, CaseWeights, ObjectiveSpec};
use super::search::{fitted_minimum, quantile, Bounds, Evaluated};
use super::OptimiseError;

/// The percentile interval of the optimum over replicates.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OptimumInterval {
    pub confidence: f64,
    pub replicates: usize,
    /// (lo, hi) of each varied factor's optimum.
    pub x: Vec<(f64, f64)>,
    /// (lo, hi) of the objective at the replicate optima.
    pub value: (f64, f64),
    /// Each replicate's optimum and its objective there, in replicate order.
    pub optima: Vec<Evaluated>,
}

/// Re-optimise over every replicate: `points` are the evaluated points (factor values and their
/// per-case vectors, as `harm_cases.parquet`), `replicate_case_weights` one case-weight table per
/// replicate (`case_id`, `annual_occupants`), `bounds` the search box and `grid` its grid
/// points per axis (the fit's neighbourhood spans a grid step each side). See the module doc.
pub fn optimum_interval(
    points: &[(Vec<f64>, DataFrame)],
    replicate_case_weights: &[DataFrame],
    spec: &ObjectiveSpec,
    bounds: &[Bounds],
    grid: usize,
    confidence: f64,
) -> Result<OptimumInterval, OptimiseError> {
    let scored: Vec<(Vec<f64>, CaseVectors)> = points
        .iter()
        .enumerate()
        .map(|(i, (x, df))| {
            let v = CaseVectors::from_frame(df, &format!("harm vectors of point {}", i + 1), spec)?;
            Ok((x.clone(), v))
        })
        .collect::<Result<_, OptimiseError>>()?;
    optimum_interval_of(
        &scored,
        replicate_case_weights,
        spec,
        bounds,
        grid,
        confidence,
    )
}

/// [`optimum_interval`] on vectors already read.
pub(crate) fn optimum_interval_of(
    points: &[(Vec<f64>, CaseVectors)],
    replicate_case_weights: &[DataFrame],
    spec: &ObjectiveSpec,
    bounds: &[Bounds],
    grid: usize,
    confidence: f64,
) -> Result<OptimumInterval, OptimiseError> {
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(OptimiseError::Settings(format!(
            "confidence {confidence} is not in (0, 1)"
        )));
    }
    if replicate_case_weights.len() < 2 {
        return Err(OptimiseError::Settings(format!(
            "{} replicate case-weight tables: an interval needs at least 2",
            replicate_case_weights.len()
        )));
    }
    if points.is_empty() || points.iter().any(|(x, _)| x.len() != bounds.len()) {
        return Err(OptimiseError::Settings(format!(
            "the points must each have {} factor values, one per axis",
            bounds.len()
        )));
    }
    let mut optima = Vec::with_capacity(replicate_case_weights.len());
    for (r, df) in replicate_case_weights.iter().enumerate() {
        let w = CaseWeights::from_frame(df, &format!("replicate {} case weights", r + 1))?;
        let curve: Vec<Evaluated> = points
            .iter()
            .map(|(x, v)| {
                Ok(Evaluated {
                    x: x.clone(),
                    value: v.score(&w, spec.kind)?.objective.total,
                })
            })
            .collect::<Result<_, OptimiseError>>()?;
        let m = fitted_minimum(&curve, bounds, grid).map_err(|e| {
            OptimiseError::Solver(format!(
                "replicate {} of the optimum's interval: {e}",
                r + 1
            ))
        })?;
        optima.push(m);
    }
    let (qlo, qhi) = ((1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0);
    let interval = |values: Vec<f64>| {
        let mut v = values;
        v.sort_by(f64::total_cmp);
        (quantile(&v, qlo), quantile(&v, qhi))
    };
    let x = (0..bounds.len())
        .map(|i| interval(optima.iter().map(|m| m.x[i]).collect()))
        .collect();
    let value = interval(optima.iter().map(|m| m.value).collect());
    Ok(OptimumInterval {
        confidence,
        replicates: optima.len(),
        x,
        value,
        optima,
    })
}

#[cfg(test)]
mod tests {
    use super::super::objective::tests::{vectors, weights};
    use super::super::objective::ObjectiveKind;
    use super::*;
    use crate::domain::VehicleClass;

    /// Two cases whose harm per occupant is a parabola in x with its minimum at 0.8 (case 1)
    /// and 1.2 (case 2): under weights (a, b) the curve is a·((x−0.8)²+1) + b·((x−1.2)²+1)
    /// (over 10), whose minimum lies at (0.8 a + 1.2 b)/(a + b).
    fn planted_points(xs: &[f64]) -> Vec<(Vec<f64>, DataFrame)> {
        noisy_points(xs, 0.0)
    }

    /// [`planted_points`] with each design's death probabilities off the parabolas by a
    /// deterministic jitter of up to ±`noise` (the same for both cases), as a simulated
    /// objective scatters around its smooth curve.
    fn noisy_points(xs: &[f64], noise: f64) -> Vec<(Vec<f64>, DataFrame)> {
        let keys = [("single", "ltv", "none"), ("headon", "car", "ltv")];
        xs.iter()
            .map(|&x| {
                let jitter = noise * (x * 7919.0).sin();
                let h = |c: f64| ((x - c).powi(2) + 1.0) / 10.0 + jitter;
                let s = [
                    [1.0 - h(0.8), 0.0, 0.0, 0.0, 0.0, 0.0, h(0.8)],
                    [1.0 - h(1.2), 0.0, 0.0, 0.0, 0.0, 0.0, h(1.2)],
                ];
                (vec![x], vectors(&[1, 2], &keys, &s, 1.0))
            })
            .collect()
    }

    fn spec() -> ObjectiveSpec {
        ObjectiveSpec {
            kind: ObjectiveKind::Harm,
            // Only a death counts: harm per occupant is s6.
            harm_weights: vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            subject: VehicleClass::Ltv,
        }
    }

    #[test]
    fn replicates_are_reoptimised_and_their_percentiles_taken() {
        // A grid and a path clustered near the unweighted optimum 1.0.
        let xs = [
            0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 0.98, 1.01, 1.003,
        ];
        let points = planted_points(&xs);
        let ab = [(1.0, 1.0), (3.0, 1.0), (1.0, 3.0), (2.0, 1.0), (1.0, 2.0)];
        let reps: Vec<DataFrame> = ab
            .iter()
            .map(|(a, b)| weights(&[1, 2], &[*a, *b]))
            .collect();
        let bounds = [Bounds { lo: 0.6, hi: 1.4 }];
        let iv = optimum_interval(&points, &reps, &spec(), &bounds, 9, 0.8).unwrap();
        let planted: Vec<f64> = ab
            .iter()
            .map(|(a, b)| (0.8 * a + 1.2 * b) / (a + b))
            .collect();
        for (m, want) in iv.optima.iter().zip(&planted) {
            assert!((m.x[0] - want).abs() < 1e-9, "{m:?} vs {want}");
        }
        // The curve at its minimum: a·((x−0.8)²+1)/10 + b·((x−1.2)²+1)/10.
        let (a, b) = ab[1];
        let x = planted[1];
        let v = (a * ((x - 0.8).powi(2) + 1.0) + b * ((x - 1.2).powi(2) + 1.0)) / 10.0;
        assert!((iv.optima[1].value - v).abs() < 1e-9);
        // Type-7 quantiles 0.1 and 0.9 of the five planted optima.
        let mut sorted = planted.clone();
        sorted.sort_by(f64::total_cmp);
        let (lo, hi) = (quantile(&sorted, 0.1), quantile(&sorted, 0.9));
        assert!(
            (iv.x[0].0 - lo).abs() < 1e-9 && (iv.x[0].1 - hi).abs() < 1e-9,
            "{iv:?}"
        );
        assert!(iv.x[0].0 < 1.0 && iv.x[0].1 > 1.0);
        assert!(iv.value.0 <= iv.value.1);
        assert_eq!((iv.replicates, iv.confidence), (5, 0.8));
    }

    /// A 9-point grid on 0.6..1.4 and an optimiser's path clustered within 0.001 of the full
    /// sample's optimum 1.0, the curve jittered by up to 2·10⁻⁵ (its rise one path step from
    /// the vertex is 2·10⁻⁹: the jitter dominates between path points). Replicate weights
    /// a = 1 + 0.1 z, b = 1 − 0.1 z put the planted optima at 1 − 0.02 z, z from −2 to 2: the
    /// interval must recover their spread, not the path's.
    #[test]
    fn replicate_optima_of_a_noisy_curve_recover_the_planted_spread() {
        let mut xs: Vec<f64> = (0..9).map(|i| 0.6 + 0.1 * f64::from(i)).collect();
        xs.extend((0..10).map(|i| 0.9995 + 0.0001 * f64::from(i)));
        let points = noisy_points(&xs, 1e-5);
        let z: Vec<f64> = (0..41).map(|i| -2.0 + 0.1 * f64::from(i)).collect();
        let reps: Vec<DataFrame> = z
            .iter()
            .map(|z| weights(&[1, 2], &[1.0 + 0.1 * z, 1.0 - 0.1 * z]))
            .collect();
        let bounds = [Bounds { lo: 0.6, hi: 1.4 }];
        let iv = optimum_interval(&points, &reps, &spec(), &bounds, 9, 0.9).unwrap();
        let planted: Vec<f64> = z.iter().map(|z| 1.0 - 0.02 * z).collect();
        let worst = iv
            .optima
            .iter()
            .zip(&planted)
            .map(|(m, want)| (m.x[0] - want).abs())
            .fold(0.0, f64::max);
        // The fit's error from the jitter: ~ 10⁻⁵ / (curvature 0.2 × a grid step 0.1).
        assert!(worst < 2e-3, "worst replicate optimum off by {worst}");
        let mut sorted = planted.clone();
        sorted.sort_by(f64::total_cmp);
        let (lo, hi) = (quantile(&sorted, 0.05), quantile(&sorted, 0.95));
        assert!(
            (iv.x[0].0 - lo).abs() < 2e-3 && (iv.x[0].1 - hi).abs() < 2e-3,
            "{:?} vs planted ({lo}, {hi})",
            iv.x[0]
        );
        // The planted interval is ±0.036: far wider than the path's 0.001.
        assert!(iv.x[0].1 - iv.x[0].0 > 0.06, "{:?}", iv.x[0]);
    }

    #[test]
    fn a_replicate_whose_fit_is_not_convex_refuses_the_interval() {
        // A curve falling towards both ends of the window: concave around its lowest point.
        let keys = [("single", "ltv", "none")];
        let points: Vec<(Vec<f64>, DataFrame)> = [0.6, 1.0, 1.4]
            .iter()
            .map(|&x: &f64| {
                let h = 0.5 - (x - 1.1).powi(2);
                (
                    vec![x],
                    vectors(&[1], &keys, &[[1.0 - h, 0.0, 0.0, 0.0, 0.0, 0.0, h]], 1.0),
                )
            })
            .collect();
        let reps = [weights(&[1], &[1.0]), weights(&[1], &[2.0])];
        let bounds = [Bounds { lo: 0.6, hi: 1.4 }];
        let e = optimum_interval(&points, &reps, &spec(), &bounds, 3, 0.9).unwrap_err();
        let e = e.to_string();
        assert!(e.contains("replicate 1") && e.contains("not convex"), "{e}");
    }

    #[test]
    fn an_interval_needs_replicates_that_cover_the_cases() {
        let points = planted_points(&[0.6, 1.0, 1.4]);
        let bounds = [Bounds { lo: 0.6, hi: 1.4 }];
        let one = [weights(&[1, 2], &[1.0, 1.0])];
        assert!(optimum_interval(&points, &one, &spec(), &bounds, 3, 0.95).is_err());
        let short = [weights(&[1], &[1.0]), weights(&[1], &[2.0])];
        let e = optimum_interval(&points, &short, &spec(), &bounds, 3, 0.95).unwrap_err();
        assert!(e.to_string().contains("replicate 1"), "{e}");
    }
}
