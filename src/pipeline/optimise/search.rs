//! The search of `fsm optimise`, free of any simulation: an objective is a closure over the
//! varied factors, so the search can be tested on planted curves.
//!
//! 1. **Grid.** The objective on `n` evenly spaced points per axis (both ends included), so the
//!    table shows the whole curve (or surface), whatever the optimiser then does.
//! 2. **Optimiser.** 1-D: Brent's method (argmin's `BrentOpt`: golden section with parabolic
//!    steps) on the bracket of the grid's lowest point and its two neighbours. 2-D: Nelder–Mead
//!    ([`crate::optim`]) from the grid's lowest point with one grid step per axis; a vertex
//!    outside the box is evaluated at its projection onto the box plus a quadratic penalty, so
//!    the simplex is pushed back inside and never simulates outside the range; vertices are
//!    evaluated on a lattice of the x tolerance, so the simplex stops once it lies in one cell.
//! 3. **Optimum.** The lowest of every evaluated point (grid and path): the optimiser refines,
//!    it can never report a point worse than the grid found.
//!
//! Points are quantised to [`QUANTUM`] before they are evaluated, so a point's folder name (and
//! its cached stages) stands for exactly the value simulated.
//!
//! The replicate interval ([`fitted_minimum`]) minimises a least-squares quadratic through a
//! replicate's evaluated points around its lowest one: see that function.

use std::cell::RefCell;
use std::collections::HashMap;

use argmin::core::{CostFunction, Executor, State, TerminationReason, TerminationStatus};
use argmin::solver::brent::BrentOpt;

use super::OptimiseError;
use crate::optim::{nelder_mead, NelderMeadSetup};

/// The resolution of an evaluated factor: far below any stiffness difference that matters,
/// far above the optimiser's floating-point noise.
pub const QUANTUM: f64 = 1e-6;

/// Points closer than this on every axis are one point.
const SAME_POINT: f64 = QUANTUM / 2.0;

/// Penalty weight of a Nelder–Mead vertex outside the box, per squared span outside.
const OUTSIDE_PENALTY: f64 = 10.0;

/// A factor's value on the quantum grid.
pub fn quantise(x: f64) -> f64 {
    (x / QUANTUM).round() * QUANTUM
}

/// One axis of the search.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Bounds {
    pub lo: f64,
    pub hi: f64,
}

impl Bounds {
    fn span(&self) -> f64 {
        self.hi - self.lo
    }
    fn clamp(&self, x: f64) -> f64 {
        x.clamp(self.lo, self.hi)
    }
}

/// What the search is asked to do.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SearchSetup {
    /// One or two axes.
    pub bounds: Vec<Bounds>,
    /// Grid points per axis (≥ 3).
    pub grid: usize,
    /// The optimiser stops when it knows the optimum to this fraction of each axis's span.
    pub x_tolerance: f64,
    /// Iteration cap of the optimiser.
    pub max_iters: u64,
}

impl SearchSetup {
    /// Check the axes, grid and tolerances.
    pub fn validate(&self) -> Result<(), OptimiseError> {
        let bad = |m: String| Err(OptimiseError::Settings(m));
        if !(1..=2).contains(&self.bounds.len()) {
            return bad(format!(
                "{} factors to vary: one or two are searched",
                self.bounds.len()
            ));
        }
        for b in &self.bounds {
            if !(b.lo.is_finite() && b.hi.is_finite() && b.lo < b.hi) {
                return bad(format!(
                    "the range {}..{} is not LO..HI with LO < HI",
                    b.lo, b.hi
                ));
            }
        }
        if self.grid < 3 {
            return bad(format!(
                "{} grid points per axis: at least 3 are needed to bracket a minimum",
                self.grid
            ));
        }
        if !(self.x_tolerance > 0.0 && self.x_tolerance < 1.0) {
            return bad(format!(
                "x tolerance {} is not a fraction of the span in (0, 1)",
                self.x_tolerance
            ));
        }
        Ok(())
    }
}

/// One evaluated point.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Evaluated {
    pub x: Vec<f64>,
    pub value: f64,
}

/// Everything the search evaluated and what it found.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchTrace {
    /// The grid, first axis outermost.
    pub grid: Vec<Evaluated>,
    /// The optimiser's requests, in order (a repeated point appears again; it is evaluated once).
    pub path: Vec<Evaluated>,
    /// The lowest evaluated point.
    pub best: Evaluated,
    /// The optimiser's iterations.
    pub iterations: u64,
    /// Whether the optimiser met its tolerance (else it stopped at the iteration cap).
    pub converged: bool,
}

impl SearchTrace {
    /// Whether the optimum lies on a bound of axis `i` (within the optimiser's tolerance): the
    /// objective falls towards the edge of the range, and the minimum may lie beyond it.
    pub fn at_bound(&self, setup: &SearchSetup, i: usize) -> bool {
        let b = &setup.bounds[i];
        let tol = 3.0 * setup.x_tolerance * b.span();
        let x = self.best.x[i];
        x - b.lo <= tol || b.hi - x <= tol
    }
}

/// Why a search stopped without a result: the objective failed (its own error), or the search.
#[derive(Debug)]
pub enum SearchFailure<E> {
    Objective(E),
    Search(OptimiseError),
}

/// The grid points of `bounds`, `n` per axis, first axis outermost, quantised.
pub fn grid_points(bounds: &[Bounds], n: usize) -> Vec<Vec<f64>> {
    let axis = |b: &Bounds| -> Vec<f64> {
        (0..n)
            .map(|i| quantise(b.lo + b.span() * i as f64 / (n - 1).max(1) as f64))
            .collect()
    };
    let mut out: Vec<Vec<f64>> = vec![Vec::new()];
    for b in bounds {
        out = out
            .into_iter()
            .flat_map(|p| {
                axis(b).into_iter().map(move |x| {
                    let mut q = p.clone();
                    q.push(x);
                    q
                })
            })
            .collect();
    }
    out
}

/// The objective behind a memo: each quantised point is evaluated once; the first error stops
/// the search and is kept for the caller.
struct Memo<F, E> {
    f: F,
    seen: HashMap<Vec<i64>, f64>,
    path: Vec<Evaluated>,
    recording: bool,
    error: Option<E>,
}

impl<F: FnMut(&[f64]) -> Result<f64, E>, E> Memo<F, E> {
    fn eval(&mut self, x: &[f64]) -> Option<f64> {
        if self.error.is_some() {
            return None;
        }
        let q: Vec<f64> = x.iter().map(|v| quantise(*v)).collect();
        let key: Vec<i64> = q.iter().map(|v| (v / QUANTUM).round() as i64).collect();
        let value = match self.seen.get(&key) {
            Some(v) => *v,
            None => match (self.f)(&q) {
                Ok(v) => {
                    self.seen.insert(key, v);
                    v
                }
                Err(e) => {
                    self.error = Some(e);
                    return None;
                }
            },
        };
        if self.recording {
            self.path.push(Evaluated { x: q, value });
        }
        Some(value)
    }
}

/// The memoised objective as argmin's 1-D problem.
struct Line<'a, F, E>(&'a RefCell<Memo<F, E>>);

impl<F: FnMut(&[f64]) -> Result<f64, E>, E> CostFunction for Line<'_, F, E> {
    type Param = f64;
    type Output = f64;
    fn cost(&self, x: &f64) -> Result<f64, argmin::core::Error> {
        self.0
            .borrow_mut()
            .eval(&[*x])
            .ok_or_else(|| argmin::core::Error::msg("the objective failed"))
    }
}

/// Minimise `f` over the box of `setup`: the grid, then the optimiser (module doc).
pub fn minimise<F, E>(setup: &SearchSetup, f: F) -> Result<SearchTrace, SearchFailure<E>>
where
    F: FnMut(&[f64]) -> Result<f64, E>,
{
    setup.validate().map_err(SearchFailure::Search)?;
    let memo = RefCell::new(Memo {
        f,
        seen: HashMap::new(),
        path: Vec::new(),
        recording: false,
        error: None,
    });
    let failed = |memo: &RefCell<Memo<F, E>>| memo.borrow_mut().error.take();
    let mut grid = Vec::new();
    for x in grid_points(&setup.bounds, setup.grid) {
        let value = memo.borrow_mut().eval(&x);
        let Some(value) = value else {
            return Err(match failed(&memo) {
                Some(e) => SearchFailure::Objective(e),
                None => SearchFailure::Search(OptimiseError::Solver(
                    "the objective gave no value".into(),
                )),
            });
        };
        grid.push(Evaluated { x, value });
    }
    let lowest = lowest(&grid).ok_or(SearchFailure::Search(OptimiseError::Solver(
        "the objective is not finite at any grid point".into(),
    )))?;
    memo.borrow_mut().recording = true;
    let solved = if setup.bounds.len() == 1 {
        brent(setup, &grid, lowest, &memo)
    } else {
        simplex(setup, &grid[lowest], &memo)
    };
    if let Some(e) = failed(&memo) {
        return Err(SearchFailure::Objective(e));
    }
    let (iterations, converged) = solved.map_err(SearchFailure::Search)?;
    let path = std::mem::take(&mut memo.borrow_mut().path);
    let best = grid
        .iter()
        .chain(&path)
        .filter(|e| e.value.is_finite())
        .min_by(|a, b| a.value.total_cmp(&b.value))
        .cloned()
        .unwrap_or_else(|| grid[lowest].clone());
    Ok(SearchTrace {
        grid,
        path,
        best,
        iterations,
        converged,
    })
}

/// Index of the lowest finite value (the first of equals).
fn lowest(points: &[Evaluated]) -> Option<usize> {
    points
        .iter()
        .enumerate()
        .filter(|(_, e)| e.value.is_finite())
        .min_by(|a, b| a.1.value.total_cmp(&b.1.value))
        .map(|(i, _)| i)
}

/// Brent on the grid bracket around point `j`.
fn brent<F, E>(
    setup: &SearchSetup,
    grid: &[Evaluated],
    j: usize,
    memo: &RefCell<Memo<F, E>>,
) -> Result<(u64, bool), OptimiseError>
where
    F: FnMut(&[f64]) -> Result<f64, E>,
{
    let a = grid[j.saturating_sub(1)].x[0];
    let b = grid[(j + 1).min(grid.len() - 1)].x[0];
    // Absolute tolerance only: the factors are of order 1, and Brent's relative term
    // (√ε |x|) is far below it.
    let solver = BrentOpt::new(a, b).set_tolerance(
        f64::EPSILON.sqrt(),
        setup.x_tolerance * setup.bounds[0].span(),
    );
    let res = Executor::new(Line(memo), solver)
        .configure(|s| s.max_iters(setup.max_iters))
        .run()
        .map_err(|e| OptimiseError::Solver(e.to_string()))?;
    let state = res.state();
    let converged = matches!(
        state.get_termination_status(),
        TerminationStatus::Terminated(TerminationReason::SolverConverged)
    );
    Ok((state.get_iter(), converged))
}

/// Nelder–Mead from the grid's lowest point.
fn simplex<F, E>(
    setup: &SearchSetup,
    start: &Evaluated,
    memo: &RefCell<Memo<F, E>>,
) -> Result<(u64, bool), OptimiseError>
where
    F: FnMut(&[f64]) -> Result<f64, E>,
{
    let steps: Vec<f64> = setup
        .bounds
        .iter()
        .zip(&start.x)
        .map(|(b, x)| {
            let h = b.span() / (setup.grid - 1) as f64;
            // towards the inside, so the first simplex lies in the box
            if x + h <= b.hi {
                h
            } else {
                -h
            }
        })
        .collect();
    // Near the minimum f ≈ f* + c·dx²: a spread of costs of tol²·|f*| leaves dx of order the
    // x tolerance for a curvature of order the objective itself.
    let scale = start.value.abs().max(f64::MIN_POSITIVE);
    let nm = NelderMeadSetup {
        start: start.x.clone(),
        steps,
        sd_tolerance: setup.x_tolerance.powi(2) * scale,
        max_iters: setup.max_iters,
    };
    let cost = |x: &[f64]| -> f64 {
        let inside: Vec<f64> = setup
            .bounds
            .iter()
            .zip(x)
            .map(|(b, v)| b.clamp(*v))
            .collect();
        let outside: f64 = setup
            .bounds
            .iter()
            .zip(x.iter().zip(&inside))
            .map(|(b, (v, c))| ((v - c) / b.span()).powi(2))
            .sum();
        // Evaluated on a lattice of the x tolerance: a simplex shrunk inside one cell has equal
        // costs and stops, where a simulated objective's jitter (finer than any cost tolerance
        // one could set) would keep it shrinking towards nothing.
        let snapped: Vec<f64> = setup
            .bounds
            .iter()
            .zip(&inside)
            .map(|(b, v)| {
                let h = setup.x_tolerance * b.span();
                b.clamp(b.lo + ((v - b.lo) / h).round() * h)
            })
            .collect();
        match memo.borrow_mut().eval(&snapped) {
            Some(f) if outside > 0.0 => f + (f.abs() + 1.0) * OUTSIDE_PENALTY * outside,
            Some(f) => f,
            // A failed evaluation: stop climbing; the error is reported after the run.
            None => f64::MAX,
        }
    };
    let m = nelder_mead(cost, &nm).map_err(|e| OptimiseError::Solver(e.to_string()))?;
    Ok((
        m.iterations,
        m.termination == crate::optim::Termination::Converged,
    ))
}

/// The minimum of a least-squares quadratic through the evaluated points around the lowest
/// one, used to re-optimise a replicate's curve from the points already simulated.
///
/// The **neighbourhood** spans two grid steps per axis (h = span / (grid − 1)): the window
/// [g − h, g + h] around the grid point g nearest the lowest point x* (at an end of the range,
/// the end's inner neighbour), so it always holds three grid points per axis (three in 1-D,
/// nine in 2-D) besides the optimiser's path points inside it. The grid points fix the curvature at the grid's scale;
/// the path points, dense near the full sample's optimum, weigh in as any other design (a fit
/// through the lowest point and its two nearest neighbours — path points 10⁻³ apart — followed
/// their jitter and kept every replicate at the full sample's path).
///
/// The **fit** is f = b0 + b·z + zᵀ B z in z = (x − x*)/h (1-D: a parabola; 2-D: the six-term
/// surface), by least squares (SVD). Its minimiser over the window is the replicate's optimum:
/// the vertex, clamped to the window in 1-D, found by cyclic coordinate minimisation with
/// clamping in 2-D (exact for a convex quadratic on a box). A fit that is not convex (curvature
/// ≤ 0, or a Hessian not positive definite) is **refused** with an error saying so, as is a
/// neighbourhood with too few distinct designs to fit.
///
/// Returns the minimiser and the fit's value there.
pub fn fitted_minimum(
    points: &[Evaluated],
    bounds: &[Bounds],
    grid: usize,
) -> Result<Evaluated, String> {
    let dim = bounds.len();
    if !(1..=2).contains(&dim) || grid < 3 {
        return Err(format!(
            "a fit needs one or two axes and at least 3 grid points per axis ({dim} axes, {grid} points)"
        ));
    }
    let pts = distinct(points);
    let j = lowest(&pts).ok_or("no finite objective at any point")?;
    let centre = pts[j].x.clone();
    let h: Vec<f64> = bounds
        .iter()
        .map(|b| b.span() / (grid - 1) as f64)
        .collect();
    // The window per axis: a grid step either side of the grid point nearest the lowest point
    // (an end's inner neighbour at an end), so it holds three grid points.
    let window: Vec<(f64, f64)> = (0..dim)
        .map(|a| {
            let g = ((centre[a] - bounds[a].lo) / h[a])
                .round()
                .clamp(1.0, (grid - 2) as f64);
            (
                bounds[a].lo + (g - 1.0) * h[a],
                bounds[a].lo + (g + 1.0) * h[a],
            )
        })
        .collect();
    // Grid points sit on the quantum lattice: a point within a quantum of an edge is inside.
    let near: Vec<&Evaluated> = pts
        .iter()
        .filter(|p| {
            (0..dim).all(|a| p.x[a] >= window[a].0 - QUANTUM && p.x[a] <= window[a].1 + QUANTUM)
        })
        .collect();
    let z = |x: &[f64]| -> Vec<f64> { (0..dim).map(|a| (x[a] - centre[a]) / h[a]).collect() };
    let terms = |z: &[f64]| -> Vec<f64> {
        if dim == 1 {
            vec![1.0, z[0], z[0] * z[0]]
        } else {
            vec![1.0, z[0], z[1], z[0] * z[0], z[0] * z[1], z[1] * z[1]]
        }
    };
    let k = if dim == 1 { 3 } else { 6 };
    let describe = || {
        window
            .iter()
            .map(|(lo, hi)| format!("[{lo:.4}, {hi:.4}]"))
            .collect::<Vec<_>>()
            .join(" × ")
    };
    if near.len() < k {
        return Err(format!(
            "{} distinct designs in the neighbourhood {}: a quadratic needs {k}",
            near.len(),
            describe()
        ));
    }
    let rows: Vec<Vec<f64>> = near.iter().map(|p| terms(&z(&p.x))).collect();
    let a = nalgebra::DMatrix::from_fn(rows.len(), k, |r, c| rows[r][c]);
    let y = nalgebra::DVector::from_iterator(near.len(), near.iter().map(|p| p.value));
    let beta = a
        .svd(true, true)
        .solve(&y, 1e-12)
        .map_err(|e| format!("least-squares quadratic over {}: {e}", describe()))?;
    let zw: Vec<(f64, f64)> = (0..dim)
        .map(|a| {
            (
                (window[a].0 - centre[a]) / h[a],
                (window[a].1 - centre[a]) / h[a],
            )
        })
        .collect();
    let not_convex = |what: String| {
        format!(
            "the least-squares quadratic over the {} designs in {} is not convex ({what}): no optimum",
            near.len(),
            describe()
        )
    };
    let zmin: Vec<f64> = if dim == 1 {
        let (b1, b2) = (beta[1], beta[2]);
        if !(b2 > 0.0 && b2.is_finite()) {
            return Err(not_convex(format!(
                "curvature {:.3e}",
                2.0 * b2 / (h[0] * h[0])
            )));
        }
        vec![(-b1 / (2.0 * b2)).clamp(zw[0].0, zw[0].1)]
    } else {
        // f = b0 + g·z + ½ zᵀ H z with H = [[2 b3, b4], [b4, 2 b5]].
        let (g1, g2) = (beta[1], beta[2]);
        let (h11, h12, h22) = (2.0 * beta[3], beta[4], 2.0 * beta[5]);
        let det = h11 * h22 - h12 * h12;
        if !(h11 > 0.0 && det > 0.0 && det.is_finite()) {
            return Err(not_convex(format!(
                "Hessian [[{h11:.3e}, {h12:.3e}], [{h12:.3e}, {h22:.3e}]] in grid steps"
            )));
        }
        let (mut u, mut v) = (-(h22 * g1 - h12 * g2) / det, -(h11 * g2 - h12 * g1) / det);
        if !((zw[0].0..=zw[0].1).contains(&u) && (zw[1].0..=zw[1].1).contains(&v)) {
            // The minimum over the window lies on its edge: coordinate descent converges to it.
            (u, v) = (u.clamp(zw[0].0, zw[0].1), v.clamp(zw[1].0, zw[1].1));
            for _ in 0..200 {
                let u1 = (-(g1 + h12 * v) / h11).clamp(zw[0].0, zw[0].1);
                let v1 = (-(g2 + h12 * u1) / h22).clamp(zw[1].0, zw[1].1);
                let moved = (u1 - u).abs().max((v1 - v).abs());
                (u, v) = (u1, v1);
                if moved < 1e-15 {
                    break;
                }
            }
        }
        vec![u, v]
    };
    let value: f64 = terms(&zmin)
        .iter()
        .zip(beta.iter())
        .map(|(t, b)| t * b)
        .sum();
    Ok(Evaluated {
        x: (0..dim).map(|a| centre[a] + zmin[a] * h[a]).collect(),
        value,
    })
}

/// Points with finite values, duplicates (closer than [`SAME_POINT`] on every axis) merged,
/// sorted by x.
fn distinct(points: &[Evaluated]) -> Vec<Evaluated> {
    let mut out: Vec<Evaluated> = Vec::with_capacity(points.len());
    for p in points.iter().filter(|p| p.value.is_finite()) {
        let dup = out.iter().any(|q| {
            q.x.iter()
                .zip(&p.x)
                .all(|(a, b)| (a - b).abs() < SAME_POINT)
        });
        if !dup {
            out.push(p.clone());
        }
    }
    out.sort_by(|a, b| {
        a.x.iter()
            .zip(&b.x)
            .map(|(u, v)| u.total_cmp(v))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

/// The `q` quantile of sorted values, linear between order statistics (R's type 7).
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
            let (lo, frac) = (h.floor() as usize, h - h.floor());
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + frac * (sorted[hi] - sorted[lo])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::convert::Infallible;

    fn setup(bounds: Vec<Bounds>, grid: usize) -> SearchSetup {
        SearchSetup {
            bounds,
            grid,
            x_tolerance: 1e-4,
            max_iters: 200,
        }
    }

    #[test]
    fn brent_finds_the_minimum_of_a_planted_convex_curve() {
        let s = setup(vec![Bounds { lo: 0.6, hi: 1.4 }], 9);
        let mut calls = 0;
        let t = minimise(&s, |x: &[f64]| {
            calls += 1;
            Ok::<_, Infallible>((x[0] - 1.13).powi(2) + 2.0)
        })
        .unwrap();
        assert!((t.best.x[0] - 1.13).abs() < 1e-3, "{:?}", t.best);
        assert!((t.best.value - 2.0).abs() < 1e-6);
        assert!(t.converged);
        assert_eq!(t.grid.len(), 9);
        assert!(!t.path.is_empty());
        // No point is evaluated twice, and the optimum is no worse than any grid point.
        assert_eq!(calls, 9 + t.path.len() - repeated(&t.path));
        assert!(t.grid.iter().all(|g| t.best.value <= g.value));
        assert!(!t.at_bound(&s, 0));
    }

    fn repeated(path: &[Evaluated]) -> usize {
        let mut seen: Vec<&Vec<f64>> = Vec::new();
        let mut n = 0;
        for p in path {
            if seen.contains(&&p.x) {
                n += 1;
            } else {
                seen.push(&p.x);
            }
        }
        n
    }

    #[test]
    fn a_monotone_curve_ends_at_its_bound() {
        let s = setup(vec![Bounds { lo: 0.6, hi: 1.4 }], 5);
        let t = minimise(&s, |x: &[f64]| Ok::<_, Infallible>(3.0 - x[0])).unwrap();
        assert!((t.best.x[0] - 1.4).abs() < 1e-9, "{:?}", t.best);
        assert!(t.at_bound(&s, 0));
    }

    #[test]
    fn nelder_mead_finds_the_minimum_of_a_planted_bowl() {
        let s = setup(
            vec![Bounds { lo: 0.6, hi: 1.4 }, Bounds { lo: 0.5, hi: 1.5 }],
            5,
        );
        let t = minimise(&s, |x: &[f64]| {
            Ok::<_, Infallible>(
                5.0 + 3.0 * (x[0] - 0.93).powi(2)
                    + (x[0] - 0.93) * (x[1] - 1.21)
                    + 2.0 * (x[1] - 1.21).powi(2),
            )
        })
        .unwrap();
        assert!((t.best.x[0] - 0.93).abs() < 1e-3, "{:?}", t.best);
        assert!((t.best.x[1] - 1.21).abs() < 1e-3, "{:?}", t.best);
        assert_eq!(t.grid.len(), 25);
        // A bowl whose minimum lies outside the box: the optimum is on its edge, never outside.
        let t = minimise(&s, |x: &[f64]| {
            Ok::<_, Infallible>((x[0] - 2.0).powi(2) + (x[1] - 1.0).powi(2))
        })
        .unwrap();
        assert!(
            (t.best.x[0] - 1.4).abs() < 1e-3 && (t.best.x[1] - 1.0).abs() < 1e-2,
            "{:?}",
            t.best
        );
        assert!(t
            .path
            .iter()
            .all(|p| (0.6..=1.4).contains(&p.x[0]) && (0.5..=1.5).contains(&p.x[1])));
    }

    #[test]
    fn an_objective_error_stops_the_search_and_is_returned() {
        let s = setup(vec![Bounds { lo: 0.6, hi: 1.4 }], 3);
        let r = minimise(&s, |x: &[f64]| {
            if x[0] > 1.2 {
                Err("simulation failed")
            } else {
                Ok(x[0])
            }
        });
        assert!(matches!(
            r,
            Err(SearchFailure::Objective("simulation failed"))
        ));
        let bad = setup(vec![Bounds { lo: 1.4, hi: 0.6 }], 3);
        assert!(matches!(
            minimise(&bad, |x: &[f64]| Ok::<_, Infallible>(x[0])),
            Err(SearchFailure::Search(OptimiseError::Settings(_)))
        ));
    }

    #[test]
    fn the_fit_recovers_a_quadratic_minimum_and_refuses_a_concave_one() {
        let b = [Bounds { lo: 0.6, hi: 1.4 }];
        let q = |x: f64| 4.0 * (x - 1.07_f64).powi(2) + 1.0;
        let pts: Vec<Evaluated> = [0.6, 0.8, 1.0, 1.2, 1.4, 1.0, 1.0701]
            .iter()
            .map(|&x| Evaluated {
                x: vec![x],
                value: q(x),
            })
            .collect();
        // Grid of 5: h = 0.2, the window around 1.0701 is [0.8, 1.2] (0.8, 1.0, 1.2, 1.0701).
        let m = fitted_minimum(&pts, &b, 5).unwrap();
        assert!(
            (m.x[0] - 1.07).abs() < 1e-9 && (m.value - 1.0).abs() < 1e-9,
            "{m:?}"
        );
        // Too few designs in the window [1.0, 1.1] of a grid of 17 (its 1.05 and 1.1 missing).
        let e = fitted_minimum(&pts, &b, 17).unwrap_err();
        assert!(e.contains("a quadratic needs 3"), "{e}");
        // Falling to the end: the window shifts inside the box and the vertex is clamped to it.
        let down: Vec<Evaluated> = [0.6, 1.0, 1.4]
            .iter()
            .map(|&x| Evaluated {
                x: vec![x],
                value: (x - 1.6).powi(2),
            })
            .collect();
        let m = fitted_minimum(&down, &b, 3).unwrap();
        assert!((m.x[0] - 1.4).abs() < 1e-12, "{m:?}");
        let cap: Vec<Evaluated> = [0.6, 1.0, 1.4]
            .iter()
            .map(|&x| Evaluated {
                x: vec![x],
                value: -(x - 1.1).powi(2),
            })
            .collect();
        let e = fitted_minimum(&cap, &b, 3).unwrap_err();
        assert!(e.contains("not convex"), "{e}");
        // 2-D: a tilted bowl sampled on a grid, with its minimum off the grid.
        let b2 = [Bounds { lo: 0.6, hi: 1.4 }, Bounds { lo: 0.6, hi: 1.4 }];
        let bowl = |x: &[f64]| {
            let (u, v) = (x[0] - 0.93, x[1] - 1.12);
            1.0 + u * u + 0.5 * u * v + 2.0 * v * v
        };
        let pts: Vec<Evaluated> = grid_points(&b2, 5)
            .into_iter()
            .map(|x| Evaluated { value: bowl(&x), x })
            .collect();
        let m = fitted_minimum(&pts, &b2, 5).unwrap();
        assert!(
            (m.x[0] - 0.93).abs() < 1e-9 && (m.x[1] - 1.12).abs() < 1e-9,
            "{m:?}"
        );
        // Its minimum (0.93, 1.62) outside the box: the fit's minimum over the window is the
        // box-constrained one, on the edge x1 = 1.4.
        let shifted = |x: &[f64]| bowl(&[x[0], x[1] - 0.5]);
        let pts: Vec<Evaluated> = grid_points(&b2, 5)
            .into_iter()
            .map(|x| Evaluated {
                value: shifted(&x),
                x,
            })
            .collect();
        let m = fitted_minimum(&pts, &b2, 5).unwrap();
        // On x1 = 1.4 (v = 1.4 − 1.62 = −0.22): ∂f/∂u = 2u + 0.5 v = 0, u = 0.055.
        assert!(
            (m.x[1] - 1.4).abs() < 1e-12 && (m.x[0] - (0.93 + 0.055)).abs() < 1e-9,
            "{m:?}"
        );
    }

    #[test]
    fn quantiles_are_type_7() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.25), 2.0);
        assert!((quantile(&v, 0.1) - 1.4).abs() < 1e-12);
        assert_eq!(quantile(&[7.0], 0.9), 7.0);
    }

    #[test]
    fn grid_points_cover_the_box_first_axis_outermost() {
        let g = grid_points(
            &[Bounds { lo: 0.6, hi: 1.4 }, Bounds { lo: 1.0, hi: 2.0 }],
            3,
        );
        assert_eq!(g.len(), 9);
        assert_eq!(g[0], vec![0.6, 1.0]);
        assert_eq!(g[1], vec![0.6, 1.5]);
        assert_eq!(g[8], vec![1.4, 2.0]);
    }
}
