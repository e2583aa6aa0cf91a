//! The one Nelder–Mead set-up the fits share (argmin's solver and executor): the caller owns the
//! problem — a cost over `&[f64]`, the start point, one simplex step per coordinate, the
//! standard-deviation tolerance and the iteration cap — and this module owns the simplex, the
//! run and the reading of the result.

use argmin::core::{CostFunction, Executor, State, TerminationReason, TerminationStatus};
use argmin::solver::neldermead::NelderMead;

/// What a Nelder–Mead run is asked to do. The simplex is `start` and, for each coordinate `i`,
/// `start` with `steps[i]` added to coordinate `i`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NelderMeadSetup {
    pub(crate) start: Vec<f64>,
    pub(crate) steps: Vec<f64>,
    /// The run stops when the standard deviation of the simplex's costs falls below this.
    pub(crate) sd_tolerance: f64,
    pub(crate) max_iters: u64,
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Termination {
    /// The simplex's costs met the tolerance.
    Converged,
    MaxIters,
    /// Any other reason argmin gives (its text).
    Other(String),
}

/// The best point a run found.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Minimum {
    pub(crate) point: Vec<f64>,
    pub(crate) cost: f64,
    pub(crate) iterations: u64,
    pub(crate) termination: Termination,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum OptimError {
    #[error("{steps} simplex steps for a start point of {dims} coordinates")]
    Steps { dims: usize, steps: usize },
    /// argmin's own error (an invalid simplex or tolerance, a failed run), as its text.
    #[error("{0}")]
    Argmin(String),
    #[error("no best parameter")]
    NoBest,
}

/// A cost closure as an argmin problem.
struct Cost<F>(F);

impl<F: Fn(&[f64]) -> f64> CostFunction for Cost<F> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok((self.0)(x))
    }
}

/// Minimise `cost` by Nelder–Mead as `setup` says. A point the cost cannot evaluate should
/// return a large finite value: the simplex then moves away from it.
pub(crate) fn nelder_mead(
    cost: impl Fn(&[f64]) -> f64,
    setup: &NelderMeadSetup,
) -> Result<Minimum, OptimError> {
    let NelderMeadSetup {
        start,
        steps,
        sd_tolerance,
        max_iters,
    } = setup;
    if steps.len() != start.len() {
        return Err(OptimError::Steps {
            dims: start.len(),
            steps: steps.len(),
        });
    }
    let mut simplex = vec![start.clone()];
    for (i, step) in steps.iter().enumerate() {
        let mut v = start.clone();
        v[i] += step;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(*sd_tolerance)
        .map_err(|e| OptimError::Argmin(e.to_string()))?;
    let res = Executor::new(Cost(cost), solver)
        .configure(|s| s.max_iters(*max_iters))
        .run()
        .map_err(|e| OptimError::Argmin(e.to_string()))?;
    let state = res.state();
    let termination = match state.get_termination_status() {
        TerminationStatus::Terminated(TerminationReason::SolverConverged) => Termination::Converged,
        TerminationStatus::Terminated(TerminationReason::MaxItersReached) => Termination::MaxIters,
        other => Termination::Other(match other {
            TerminationStatus::Terminated(r) => r.text().to_string(),
            TerminationStatus::NotTerminated => "not terminated".into(),
        }),
    };
    Ok(Minimum {
        point: state.get_best_param().cloned().ok_or(OptimError::NoBest)?,
        cost: state.get_best_cost(),
        iterations: state.get_iter(),
        termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_a_shifted_quadratic() {
        let setup = NelderMeadSetup {
            start: vec![0.0, 0.0],
            steps: vec![0.5, 0.5],
            sd_tolerance: 1e-14,
            max_iters: 2000,
        };
        let m = nelder_mead(
            |x| (x[0] - 1.5).powi(2) + 3.0 * (x[1] + 0.5).powi(2),
            &setup,
        )
        .unwrap();
        assert!((m.point[0] - 1.5).abs() < 1e-5 && (m.point[1] + 0.5).abs() < 1e-5);
        assert!(m.cost < 1e-10);
        assert_eq!(m.termination, Termination::Converged);
        assert!(m.iterations > 0 && m.iterations < 2000);
    }

    #[test]
    fn runs_exactly_as_argmin_run_directly_on_the_same_simplex() {
        // Rosenbrock from (-1.2, 1): many steps of every kind, so any change in the simplex or
        // the settings shows in the last bits.
        let f = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let setup = NelderMeadSetup {
            start: vec![-1.2, 1.0],
            steps: vec![0.12, -0.1],
            sd_tolerance: 1e-13,
            max_iters: 400,
        };
        let ours = nelder_mead(f, &setup).unwrap();
        let simplex = vec![
            vec![-1.2, 1.0],
            vec![-1.2 + 0.12, 1.0],
            vec![-1.2, 1.0 - 0.1],
        ];
        let solver = NelderMead::new(simplex).with_sd_tolerance(1e-13).unwrap();
        let res = Executor::new(Cost(f), solver)
            .configure(|s| s.max_iters(400))
            .run()
            .unwrap();
        let st = res.state();
        assert_eq!(ours.point, st.get_best_param().cloned().unwrap());
        assert_eq!(ours.cost.to_bits(), st.get_best_cost().to_bits());
        assert_eq!(ours.iterations, st.get_iter());
        assert!(ours.cost < 1e-6, "{}", ours.cost);
    }

    #[test]
    fn stops_at_the_iteration_cap_and_checks_the_steps() {
        let setup = NelderMeadSetup {
            start: vec![3.0],
            steps: vec![0.1],
            sd_tolerance: 0.0,
            max_iters: 5,
        };
        let m = nelder_mead(|x| x[0] * x[0], &setup).unwrap();
        assert_eq!((m.iterations, m.termination), (5, Termination::MaxIters));
        assert!(m.cost < 9.0);
        let bad = NelderMeadSetup {
            steps: vec![0.1, 0.1],
            ..setup
        };
        assert_eq!(
            nelder_mead(|x| x[0], &bad),
            Err(OptimError::Steps { dims: 1, steps: 2 })
        );
    }
}
