//! `fsm optimise`: the vehicle stiffness factor(s) that minimise the crash environment's total
//! harm, searched by re-simulating the vehicles at each evaluated design.
//!
//! The baseline pipeline's stages run first (or are reused from the folder's stage cache) up to
//! harm. Each evaluated point is then a physics scenario of the baseline (as
//! `pipelines/ltv-stiffness.toml` is): in its own folder `optimise/<factor>=<value>/` the vehicle
//! stage re-runs with the point's stiffness, the occupant stage predicts with the *baseline's*
//! approximating functions (so vehicles the change does not touch keep their responses), the
//! injury stage gives the point's harm vectors, and a harm stage sums them under the baseline's
//! case weights (the crash environment is held fixed: a design change is judged over the same
//! impact-speed distribution). A repeated point reuses its folder's cached stages.
//!
//! The objective ([`objective`]) is a pure function of case weights and the harm stage's per-case
//! vectors, and the search ([`search`]) a pure function of a closure, so both are tested without
//! simulation. [`interval::optimum_interval`] re-scores the same evaluated points under replicate
//! case weights and re-optimises each replicate.
//!
//! Outputs, in the run folder: `optimise.parquet` (the baseline, every grid and path point, the
//! optimum with its interval), `optimise_change.parquet` (the paper's Table 2 of the optimum
//! against the baseline) and `figures/optimise.svg`.

pub(crate) mod figure;
pub mod interval;
pub mod objective;
pub mod search;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use polars::prelude::*;
use serde::Serialize;

pub use interval::{optimum_interval, OptimumInterval};
pub use objective::{objective, ObjectiveKind, ObjectiveSpec, Scores, Split};
pub use search::{Bounds, Evaluated, SearchSetup};

use super::runner::{Output, Run, RunOptions, StageReport};
use super::{HarmInputs, Pipeline, PipelineError};
use crate::domain::VehicleClass;
use crate::layout;
use crate::table::read_parquet;
use objective::{CaseVectors, CaseWeights};
use search::SearchFailure;

/// Errors of the search, the objective and the interval.
#[derive(Debug, thiserror::Error)]
pub enum OptimiseError {
    #[error(transparent)]
    Table(#[from] crate::table::TableError),
    #[error("{table}: {message}")]
    Input { table: String, message: String },
    /// A setting or argument out of range; the message names it.
    #[error("{0}")]
    Settings(String),
    #[error("optimiser: {0}")]
    Solver(String),
    #[error("figure: {0}")]
    Figure(String),
    #[error(transparent)]
    Polars(#[from] PolarsError),
}

impl OptimiseError {
    pub(crate) fn input(table: &str, message: impl Into<String>) -> Self {
        OptimiseError::Input {
            table: table.to_string(),
            message: message.into(),
        }
    }
}

const STAGE: &str = "optimise";

fn stage_err(e: OptimiseError) -> PipelineError {
    PipelineError::Solver {
        stage: STAGE.into(),
        what: "the harm-minimising search",
        source: Box::new(e),
    }
}

/// A vehicle design factor the search can vary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Factor {
    /// `[vehicle] ltv_stiffness`: every spring of the LTV model.
    LtvStiffness,
    /// `[vehicle] car_stiffness`: every spring of the car model.
    CarStiffness,
}

impl Factor {
    pub const ALL: [Factor; 2] = [Factor::LtvStiffness, Factor::CarStiffness];

    /// The `[vehicle]` key (and the column of the tables).
    pub fn name(self) -> &'static str {
        match self {
            Factor::LtvStiffness => "ltv_stiffness",
            Factor::CarStiffness => "car_stiffness",
        }
    }

    /// The vehicle class it changes: the "self" of the protection split.
    pub fn class(self) -> VehicleClass {
        match self {
            Factor::LtvStiffness => VehicleClass::Ltv,
            Factor::CarStiffness => VehicleClass::Car,
        }
    }

    fn get(self, v: &crate::vehicle::VehicleSettings) -> f64 {
        match self {
            Factor::LtvStiffness => v.ltv_stiffness,
            Factor::CarStiffness => v.car_stiffness,
        }
    }

    fn set(self, v: &mut crate::vehicle::VehicleSettings, x: f64) {
        match self {
            Factor::LtvStiffness => v.ltv_stiffness = x,
            Factor::CarStiffness => v.car_stiffness = x,
        }
    }
}

/// One varied factor and its range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vary {
    pub factor: Factor,
    pub bounds: Bounds,
}

impl std::str::FromStr for Vary {
    type Err = OptimiseError;

    /// `NAME=LO..HI`, e.g. `ltv_stiffness=0.6..1.4`.
    fn from_str(text: &str) -> Result<Self, OptimiseError> {
        let bad = |why: String| OptimiseError::Settings(format!("`{text}`: {why}"));
        let (name, range) = text
            .split_once('=')
            .ok_or_else(|| bad("expected NAME=LO..HI, e.g. ltv_stiffness=0.6..1.4".into()))?;
        let factor = Factor::ALL
            .into_iter()
            .find(|f| f.name() == name.trim())
            .ok_or_else(|| {
                bad(format!(
                    "`{}` is not a factor that can be varied ({})",
                    name.trim(),
                    Factor::ALL.map(Factor::name).join(", ")
                ))
            })?;
        let (lo, hi) = range
            .split_once("..")
            .ok_or_else(|| bad("expected a range LO..HI, e.g. 0.6..1.4".into()))?;
        let num = |s: &str| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("`{}` is not a number", s.trim())))
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        // A spring factor must be positive ([vehicle] validates the same); the range must
        // have room for a grid.
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi) {
            return Err(bad(format!(
                "the range {lo}..{hi} must have 0 < LO < HI (stiffness factors are positive)"
            )));
        }
        Ok(Vary {
            factor,
            bounds: Bounds { lo, hi },
        })
    }
}

/// Grid points per axis that a search takes (3 brackets a minimum; 41² = 1681 simulated
/// designs in 2-D is already hours).
pub const GRID_RANGE: std::ops::RangeInclusive<usize> = 3..=41;

/// The search's tolerance on each factor, as a fraction of its range: the optimiser stops when
/// it knows the optimum to ±3 × this (±0.0024 in stiffness over 0.6..1.4).
const X_TOLERANCE: f64 = 1e-3;
/// Iteration caps: Brent converges in ~10–20, Nelder–Mead in 2-D in ~30–60.
const MAX_ITERS_1D: u64 = 40;
const MAX_ITERS_2D: u64 = 80;

/// What `fsm optimise` is asked to do, validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptimiseSettings {
    pub vary: Vec<Vary>,
    pub objective: ObjectiveKind,
    pub grid: usize,
}

impl OptimiseSettings {
    /// Check one or two distinct factors and the grid size.
    pub fn new(
        vary: Vec<Vary>,
        objective: ObjectiveKind,
        grid: usize,
    ) -> Result<Self, OptimiseError> {
        if !(1..=2).contains(&vary.len()) {
            return Err(OptimiseError::Settings(format!(
                "{} factors given: vary one or two",
                vary.len()
            )));
        }
        if vary.len() == 2 && vary[0].factor == vary[1].factor {
            return Err(OptimiseError::Settings(format!(
                "`{}` is varied twice",
                vary[0].factor.name()
            )));
        }
        if !GRID_RANGE.contains(&grid) {
            return Err(OptimiseError::Settings(format!(
                "{grid} points per axis: the grid takes {} to {}",
                GRID_RANGE.start(),
                GRID_RANGE.end()
            )));
        }
        Ok(OptimiseSettings {
            vary,
            objective,
            grid,
        })
    }

    /// The search of these settings.
    pub fn setup(&self) -> SearchSetup {
        SearchSetup {
            bounds: self.vary.iter().map(|v| v.bounds).collect(),
            grid: self.grid,
            x_tolerance: X_TOLERANCE,
            max_iters: if self.vary.len() == 1 {
                MAX_ITERS_1D
            } else {
                MAX_ITERS_2D
            },
        }
    }

    /// The folder of a point inside the run folder: `optimise/ltv_stiffness=0.850000`.
    fn folder(&self, x: &[f64]) -> String {
        let parts: Vec<String> = self
            .vary
            .iter()
            .zip(x)
            .map(|(v, x)| format!("{}={x:.6}", v.factor.name()))
            .collect();
        format!("{}/{}", layout::OPTIMISE_DIR, parts.join(","))
    }
}

/// One evaluated design.
#[derive(Debug, Clone)]
struct Point {
    x: Vec<f64>,
    folder: String,
    scores: Scores,
    vectors: CaseVectors,
}

/// What `fsm optimise` found.
#[derive(Debug, Clone)]
pub struct OptimiseOutcome {
    /// `optimise.parquet` as written.
    pub table: DataFrame,
    /// `optimise_change.parquet` as written.
    pub change: DataFrame,
    /// The varied factors' names.
    pub factors: Vec<&'static str>,
    /// The optimum's factor values and scores.
    pub optimum: Vec<f64>,
    pub optimum_scores: Scores,
    /// The baseline design's factor values and scores.
    pub baseline: Vec<f64>,
    pub baseline_scores: Scores,
    /// Whether the optimum lies on a bound of each axis (the curve falls towards the edge).
    pub at_bound: Vec<bool>,
    /// The replicate interval, when replicate case weights were given.
    pub interval: Option<OptimumInterval>,
    /// Distinct designs evaluated, and of those simulated by this run (the rest were cached).
    pub evaluated: usize,
    pub simulated: usize,
    pub iterations: u64,
    pub converged: bool,
    /// What a reader should know (a bound reached, extrapolated approximating functions, no
    /// interval); also in the manifest's `optimise` stage.
    pub notes: Vec<String>,
    pub out_dir: PathBuf,
    pub reports: Vec<StageReport>,
}

/// Where the optimum's interval comes from.
#[derive(Debug, Clone, Copy)]
pub enum Replicates<'a> {
    /// No interval.
    None,
    /// These replicate case-weight tables (`case_id`, `annual_occupants`).
    Given(&'a [DataFrame]),
    /// This many survey-design replicates of the run's statistics (`[uncertainty] seed`), the
    /// uncertainty stage's Rao–Wu bootstrap; 0: no interval.
    Design(usize),
}

/// Run the baseline stages up to harm (reusing cached ones), search the design that minimises
/// the objective, and write the outputs (module doc). `replicates` (one case-weight table per
/// survey replicate: `case_id`, `annual_occupants`) gives the optimum its interval
/// ([`interval`]); without them the interval columns stay empty and a note says so.
pub fn run_optimise(
    p: &Pipeline,
    settings: &OptimiseSettings,
    opts: RunOptions,
    replicates: Replicates,
) -> Result<OptimiseOutcome, PipelineError> {
    let mut run = Run::open(p, opts)?;
    super::prepare_raw(p)?;
    super::run_ingest(&mut run, p)?;
    super::run_vehicle(&mut run, p)?;
    super::run_stats(&mut run, p)?;
    super::run_occupant(&mut run, p)?;
    super::run_injury(&mut run, p)?;
    super::run_harm(&mut run, p)?;
    let base_dir = run.out_dir().to_path_buf();

    let spec = ObjectiveSpec {
        kind: settings.objective,
        harm_weights: super::outputs::harm_weights(p)?.0,
        subject: settings.vary[0].factor.class(),
    };
    let weights_path = base_dir.join(layout::HARM_CASE_WEIGHTS);
    let base_weights =
        CaseWeights::from_frame(&read_parquet(&weights_path)?, layout::HARM_CASE_WEIGHTS)
            .map_err(stage_err)?;
    let base_cases = read_parquet(base_dir.join(layout::HARM_CASES))?;
    let baseline_scores = CaseVectors::from_frame(&base_cases, layout::HARM_CASES, &spec)
        .and_then(|v| v.score(&base_weights, spec.kind))
        .map_err(stage_err)?;
    let baseline: Vec<f64> = settings
        .vary
        .iter()
        .map(|v| v.factor.get(&p.vehicle))
        .collect();

    let bar = progress_bar(opts);
    let t0 = Instant::now();
    let mut points: BTreeMap<String, Point> = BTreeMap::new();
    let mut simulated = 0;
    let setup = settings.setup();
    let n_grid = setup.grid.pow(setup.bounds.len() as u32);
    bar.set_length(n_grid as u64);
    let mut evaluator = Evaluator {
        run: &run,
        p,
        settings,
        spec: &spec,
        base_dir: &base_dir,
        base_weights: &base_weights,
        opts,
        bar: &bar,
    };
    let trace = search::minimise(&setup, |x: &[f64]| {
        let (point, ran) = evaluator.evaluate(x, points.len() + 1, n_grid)?;
        simulated += usize::from(ran);
        let value = point.scores.objective.total;
        points.insert(point.folder.clone(), point);
        Ok::<f64, PipelineError>(value)
    })
    .map_err(|f| match f {
        SearchFailure::Objective(e) => e,
        SearchFailure::Search(e) => stage_err(e),
    })?;
    bar.finish_and_clear();
    remove_other_points(&base_dir, &points)?;

    let best = points.get(&settings.folder(&trace.best.x)).ok_or_else(|| {
        stage_err(OptimiseError::Solver(
            "the optimum was not evaluated".into(),
        ))
    })?;
    let drawn;
    let replicate_case_weights = match replicates {
        Replicates::None => None,
        Replicates::Given(r) => Some(r),
        Replicates::Design(0) => None,
        Replicates::Design(n) => {
            drawn = super::uncertainty::replicate_case_weights(&base_dir, p, n)?;
            Some(drawn.as_slice())
        }
    };
    let interval = match replicate_case_weights {
        Some(reps) => {
            let scored: Vec<(Vec<f64>, CaseVectors)> = points
                .values()
                .map(|pt| (pt.x.clone(), pt.vectors.clone()))
                .collect();
            Some(
                interval::optimum_interval_of(
                    &scored,
                    reps,
                    &spec,
                    &setup.bounds,
                    setup.grid,
                    p.stats.confidence,
                )
                .map_err(stage_err)?,
            )
        }
        None => None,
    };
    let at_bound: Vec<bool> = (0..setup.bounds.len())
        .map(|i| trace.at_bound(&setup, i))
        .collect();
    let notes = notes(p, settings, &trace.best.x, &at_bound, interval.is_some());

    let base_harm_path = base_dir.join(layout::HARM);
    let best_harm_path = base_dir.join(&best.folder).join(layout::HARM);
    let change = change_table(settings, p, &best.x, &best_harm_path, &base_harm_path)?;
    let rows = Rows {
        settings,
        p,
        spec: &spec,
        points: &points,
    };
    let table = rows
        .table(&trace, (&baseline, &baseline_scores), interval.as_ref())
        .map_err(stage_err)?;
    let figure_points: Vec<figure::FigurePoint> = points
        .values()
        .map(|pt| figure::FigurePoint {
            x: pt.x.clone(),
            change: Split {
                total: pt.scores.objective.total - baseline_scores.objective.total,
                self_protection: pt.scores.objective.self_protection
                    - baseline_scores.objective.self_protection,
                partner_protection: pt.scores.objective.partner_protection
                    - baseline_scores.objective.partner_protection,
            },
            on_grid: trace.grid.iter().any(|g| g.x == pt.x),
        })
        .collect();
    let factors: Vec<&'static str> = settings.vary.iter().map(|v| v.factor.name()).collect();
    let svg = figure::figure(&figure::FigureInput {
        factors: &factors,
        kind: spec.kind,
        points: &figure_points,
        optimum: &best.x,
        note: format!(
            "{} ({}): the baseline design's {} is {:.2} {}; {} designs simulated under the baseline's case weights and approximating functions",
            p.name,
            p.years,
            spec.kind.name(),
            baseline_scores.objective.total,
            spec.kind.unit(),
            points.len()
        ),
    })
    .map_err(stage_err)?;

    let mut inputs = vec![base_harm_path.clone(), weights_path.clone()];
    inputs.extend(
        points
            .values()
            .map(|pt| base_dir.join(&pt.folder).join(layout::HARM_CASES)),
    );
    inputs.push(best_harm_path);
    let fingerprint = (
        settings,
        &interval,
        (trace.iterations, trace.converged),
        &trace.path,
    );
    let (out_table, out_change) = (table.clone(), change.clone());
    run.stage(STAGE, &inputs, &fingerprint, |_bar| {
        Ok(vec![
            (layout::OPTIMISE.into(), Output::Table(out_table)),
            (layout::OPTIMISE_CHANGE.into(), Output::Table(out_change)),
            (
                layout::OPTIMISE_FIGURE.into(),
                Output::File(svg.into_bytes()),
            ),
        ])
    })?;
    run.annotate(STAGE, notes.clone());
    if opts.stage_lines {
        eprintln!(
            "{:>22}  {} designs in {:.1} s ({simulated} simulated, {} reused)",
            STAGE,
            points.len(),
            t0.elapsed().as_secs_f64(),
            points.len() - simulated
        );
    }
    let optimum = best.x.clone();
    let optimum_scores = best.scores;
    let evaluated = points.len();
    let reports = run.finish()?;
    Ok(OptimiseOutcome {
        table,
        change,
        factors,
        optimum,
        optimum_scores,
        baseline,
        baseline_scores,
        at_bound,
        interval,
        evaluated,
        simulated,
        iterations: trace.iterations,
        converged: trace.converged,
        notes,
        out_dir: p.output_dir(),
        reports,
    })
}

fn progress_bar(opts: RunOptions) -> ProgressBar {
    if !opts.progress {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>22} {spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_prefix(STAGE);
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// Evaluates designs in their folders inside the run.
struct Evaluator<'a> {
    run: &'a Run,
    p: &'a Pipeline,
    settings: &'a OptimiseSettings,
    spec: &'a ObjectiveSpec,
    base_dir: &'a Path,
    base_weights: &'a CaseWeights,
    opts: RunOptions,
    bar: &'a ProgressBar,
}

impl Evaluator<'_> {
    /// Simulate (or reuse) the design `x` and score it; whether any of its stages ran.
    fn evaluate(
        &mut self,
        x: &[f64],
        n: usize,
        n_grid: usize,
    ) -> Result<(Point, bool), PipelineError> {
        let folder = self.settings.folder(x);
        let mut q = self.p.clone();
        for (v, value) in self.settings.vary.iter().zip(x) {
            v.factor.set(&mut q.vehicle, *value);
        }
        // Only the harm totals are needed at a point: no scenarios, no fleet-mix sweep.
        q.harm.scenarios.clear();
        q.harm.fleet_mix.ltv_shares.clear();
        let label = folder.rsplit('/').next().unwrap_or(&folder).to_string();
        if n > n_grid {
            self.bar.inc_length(1);
        }
        self.bar.set_message(label.clone());
        let sub_opts = RunOptions {
            progress: false,
            stage_lines: false,
            ..self.opts
        };
        let t0 = Instant::now();
        let mut sub = self.run.sub_run(&q, &folder, sub_opts)?;
        let dir = sub.out_dir().to_path_buf();
        // The baseline's approximating functions, as a physics scenario uses them.
        copy_if_changed(
            &self.base_dir.join(layout::APPROX_FITS),
            &dir.join(layout::APPROX_FITS),
        )?;
        let mut reports = vec![
            super::run_vehicle(&mut sub, &q)?,
            super::run_occupant_predict(&mut sub, &q)?,
            super::run_injury(&mut sub, &q)?,
        ];
        let mut inputs = super::harm_inputs_in(self.base_dir);
        inputs.harm_vectors = dir.join(layout::HARM_VECTORS);
        reports.push(point_harm(&mut sub, &q, &inputs, &label)?);
        sub.finish()?;
        let ran = reports.iter().any(|r| r.status == "ran");
        let cases = read_parquet(dir.join(layout::HARM_CASES))?;
        let vectors = CaseVectors::from_frame(
            &cases,
            &format!("{folder}/{}", layout::HARM_CASES),
            self.spec,
        )
        .map_err(stage_err)?;
        let scores = vectors
            .score(self.base_weights, self.spec.kind)
            .map_err(stage_err)?;
        self.bar.inc(1);
        if self.opts.stage_lines {
            let line = format!(
                "{:>22}  {:<6} {:>7.2} s  {} = {:.4} {}",
                format!("{STAGE} {label}"),
                if ran { "ran" } else { "cached" },
                t0.elapsed().as_secs_f64(),
                self.spec.kind.name(),
                scores.objective.total,
                self.spec.kind.unit()
            );
            if self.bar.is_hidden() {
                eprintln!("{line}");
            } else {
                self.bar.println(line);
            }
        }
        Ok((
            Point {
                x: x.to_vec(),
                folder,
                scores,
                vectors,
            },
            ran,
        ))
    }
}

/// The harm stage of a point: its harm vectors under the baseline's case weights and field
/// tables (`harm.parquet`, `harm_cases.parquet` in its folder).
fn point_harm(
    sub: &mut Run,
    q: &Pipeline,
    inputs: &HarmInputs,
    label: &str,
) -> Result<StageReport, PipelineError> {
    let (calibration, cal_file) = super::field_calibration(q)?;
    let (weights, weights_file) = super::outputs::harm_weights(q)?;
    let mut files_in = inputs.paths();
    files_in.extend(cal_file);
    files_in.extend(weights_file);
    let settings = (q.harm.stage_fingerprint(), label, &weights);
    sub.stage("harm", &files_in, &settings, |_bar| {
        let err = PipelineError::stage_fn("harm");
        let t = inputs.read()?;
        let h = crate::harm::run(&q.harm, &t.inputs(&calibration)).map_err(&err)?;
        let harm = crate::harm::outputs::with_fatal_equivalents(h.harm, &weights)
            .and_then(|df| crate::harm::outputs::with_scenario(df, label))
            .map_err(&err)?;
        let cases = crate::harm::outputs::with_scenario(h.cases, label).map_err(&err)?;
        Ok(vec![
            (layout::HARM.into(), Output::Table(harm)),
            (layout::HARM_CASES.into(), Output::Table(cases)),
        ])
    })
}

/// Copy `from` to `to` unless it already holds the same bytes (a cached point keeps its file).
fn copy_if_changed(from: &Path, to: &Path) -> Result<(), PipelineError> {
    let bytes = std::fs::read(from).map_err(|source| PipelineError::Io {
        path: from.to_path_buf(),
        source,
    })?;
    if std::fs::read(to).ok().as_deref() == Some(bytes.as_slice()) {
        return Ok(());
    }
    let mut set = crate::table::OutputSet::new();
    set.bytes(to, &bytes)?;
    set.commit()?;
    Ok(())
}

/// Remove the folders of points this search did not evaluate (an earlier search's), so the run
/// folder holds this run only.
fn remove_other_points(dir: &Path, points: &BTreeMap<String, Point>) -> Result<(), PipelineError> {
    let top = dir.join(layout::OPTIMISE_DIR);
    let Ok(entries) = std::fs::read_dir(&top) else {
        return Ok(());
    };
    for e in entries.flatten() {
        let rel = format!(
            "{}/{}",
            layout::OPTIMISE_DIR,
            e.file_name().to_string_lossy()
        );
        if e.path().is_dir() && !points.contains_key(&rel) {
            std::fs::remove_dir_all(e.path()).map_err(|source| PipelineError::Io {
                path: e.path(),
                source,
            })?;
        }
    }
    Ok(())
}

/// The notes of a search: an optimum on a bound, a range beyond the approximating functions'
/// training pulses, no interval.
fn notes(
    p: &Pipeline,
    settings: &OptimiseSettings,
    optimum: &[f64],
    at_bound: &[bool],
    has_interval: bool,
) -> Vec<String> {
    let mut out = Vec::new();
    for ((v, x), bound) in settings.vary.iter().zip(optimum).zip(at_bound) {
        if *bound {
            out.push(format!(
                "the optimum {} = {x:.4} lies on a bound of the range {}..{}: the objective \
                 falls towards that edge, and its minimum may lie beyond it",
                v.factor.name(),
                v.bounds.lo,
                v.bounds.hi
            ));
        }
    }
    // Surrogate-trained functions are fitted on designed pulses of these stiffness factors.
    if p.occupant.training.is_none() {
        let f = &p.occupant.design.stiffness_factors;
        let lo = f.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = f.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for v in &settings.vary {
            if v.bounds.lo < lo || v.bounds.hi > hi {
                out.push(format!(
                    "{} ranges over {}..{}, beyond the stiffness factors {lo}..{hi} of the \
                     approximating functions' training pulses ([occupant.design]): there the \
                     occupant responses are extrapolated",
                    v.factor.name(),
                    v.bounds.lo,
                    v.bounds.hi
                ));
            }
        }
    }
    if !has_interval {
        out.push(
            "no replicate case weights were given: the optimum has no interval (the \
             interval columns are empty)"
                .into(),
        );
    }
    out
}

/// The change table (Table 2 layout) of the optimum against the baseline, with the design's
/// factor values in front.
fn change_table(
    settings: &OptimiseSettings,
    p: &Pipeline,
    x: &[f64],
    optimum_harm: &Path,
    baseline_harm: &Path,
) -> Result<DataFrame, PipelineError> {
    let err = PipelineError::stage_fn(STAGE);
    let mut df =
        crate::harm::change_table(&read_parquet(optimum_harm)?, &read_parquet(baseline_harm)?)
            .map_err(&err)?;
    let n = df.height();
    let (ltv, car) = design_values(settings, p, x);
    let front = [
        Column::new("scenario".into(), vec![STAGE; n]),
        Column::new("reference".into(), vec!["baseline"; n]),
        Column::new("ltv_stiffness".into(), vec![ltv; n]),
        Column::new("car_stiffness".into(), vec![car; n]),
    ];
    for (i, c) in front.into_iter().enumerate() {
        df.insert_column(i, c)
            .map_err(PipelineError::stage_fn(STAGE))?;
    }
    Ok(df)
}

/// The LTV and car stiffness of a design: the varied factors' values, the pipeline's for the
/// others.
fn design_values(settings: &OptimiseSettings, p: &Pipeline, x: &[f64]) -> (f64, f64) {
    let mut v = p.vehicle.clone();
    for (vary, value) in settings.vary.iter().zip(x) {
        vary.factor.set(&mut v, *value);
    }
    (v.ltv_stiffness, v.car_stiffness)
}

/// The rows of `optimise.parquet`.
struct Rows<'a> {
    settings: &'a OptimiseSettings,
    p: &'a Pipeline,
    spec: &'a ObjectiveSpec,
    points: &'a BTreeMap<String, Point>,
}

#[derive(Default)]
struct RowColumns {
    kind: Vec<&'static str>,
    iteration: Vec<Option<i32>>,
    folder: Vec<String>,
    ltv: Vec<f64>,
    car: Vec<f64>,
    value: Vec<f64>,
    own: Vec<f64>,
    partner: Vec<f64>,
    harm: Vec<f64>,
    mais3: Vec<f64>,
    deaths: Vec<f64>,
}

impl Rows<'_> {
    fn push(
        &self,
        c: &mut RowColumns,
        kind: &'static str,
        iteration: Option<i32>,
        x: &[f64],
        folder: String,
        s: &Scores,
    ) {
        let (ltv, car) = design_values(self.settings, self.p, x);
        c.kind.push(kind);
        c.iteration.push(iteration);
        c.folder.push(folder);
        c.ltv.push(ltv);
        c.car.push(car);
        c.value.push(s.objective.total);
        c.own.push(s.objective.self_protection);
        c.partner.push(s.objective.partner_protection);
        c.harm.push(s.harm_fatal_equivalents);
        c.mais3.push(s.mais3plus_occupants);
        c.deaths.push(s.expected_deaths);
    }

    fn scores(&self, x: &[f64]) -> Result<(&Scores, String), OptimiseError> {
        let folder = self.settings.folder(x);
        let pt = self
            .points
            .get(&folder)
            .ok_or_else(|| OptimiseError::Solver(format!("{folder} was not evaluated")))?;
        Ok((&pt.scores, folder))
    }

    /// Baseline, grid, path and optimum rows; the interval on the optimum's.
    fn table(
        &self,
        trace: &search::SearchTrace,
        (base_x, base): (&[f64], &Scores),
        interval: Option<&OptimumInterval>,
    ) -> Result<DataFrame, OptimiseError> {
        let mut c = RowColumns::default();
        self.push(&mut c, "baseline", None, base_x, ".".into(), base);
        for g in &trace.grid {
            let (s, f) = self.scores(&g.x)?;
            self.push(&mut c, "grid", None, &g.x, f, s);
        }
        for (i, e) in trace.path.iter().enumerate() {
            let (s, f) = self.scores(&e.x)?;
            self.push(&mut c, "path", Some(i as i32 + 1), &e.x, f, s);
        }
        let (s, f) = self.scores(&trace.best.x)?;
        self.push(&mut c, "optimum", None, &trace.best.x, f, s);
        let n = c.kind.len();
        // Interval columns: on the optimum row only (the last), for the varied factors only.
        let on_optimum = |v: Option<f64>| -> Vec<Option<f64>> {
            (0..n).map(|i| if i + 1 == n { v } else { None }).collect()
        };
        let factor_interval = |f: Factor, hi: bool| -> Option<f64> {
            let iv = interval?;
            let i = self.settings.vary.iter().position(|v| v.factor == f)?;
            let (l, h) = iv.x.get(i)?;
            Some(if hi { *h } else { *l })
        };
        let columns = vec![
            Column::new("kind".into(), c.kind),
            Column::new("iteration".into(), c.iteration),
            Column::new("point".into(), c.folder),
            Column::new("ltv_stiffness".into(), c.ltv),
            Column::new("car_stiffness".into(), c.car),
            Column::new("objective".into(), vec![self.spec.kind.name(); n]),
            Column::new("value".into(), c.value),
            Column::new("self_protection".into(), c.own),
            Column::new("partner_protection".into(), c.partner),
            Column::new("harm_fatal_equivalents".into(), c.harm),
            Column::new("mais3plus_occupants".into(), c.mais3),
            Column::new("expected_deaths".into(), c.deaths),
            Column::new("value_lo".into(), on_optimum(interval.map(|i| i.value.0))),
            Column::new("value_hi".into(), on_optimum(interval.map(|i| i.value.1))),
            Column::new(
                "ltv_stiffness_lo".into(),
                on_optimum(factor_interval(Factor::LtvStiffness, false)),
            ),
            Column::new(
                "ltv_stiffness_hi".into(),
                on_optimum(factor_interval(Factor::LtvStiffness, true)),
            ),
            Column::new(
                "car_stiffness_lo".into(),
                on_optimum(factor_interval(Factor::CarStiffness, false)),
            ),
            Column::new(
                "car_stiffness_hi".into(),
                on_optimum(factor_interval(Factor::CarStiffness, true)),
            ),
            Column::new(
                "replicates".into(),
                (0..n)
                    .map(|i| {
                        interval
                            .filter(|_| i + 1 == n)
                            .map(|iv| iv.replicates as i64)
                    })
                    .collect::<Vec<_>>(),
            ),
            Column::new(
                "confidence".into(),
                on_optimum(interval.map(|i| i.confidence)),
            ),
        ];
        Ok(DataFrame::new(n, columns)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vary_flags_parse_and_name_what_is_wrong() {
        let v: Vary = "ltv_stiffness=0.6..1.4".parse().unwrap();
        assert_eq!(v.factor, Factor::LtvStiffness);
        assert_eq!((v.bounds.lo, v.bounds.hi), (0.6, 1.4));
        let v: Vary = " car_stiffness = 0.8 .. 1.2".parse().unwrap();
        assert_eq!(v.factor, Factor::CarStiffness);
        for (bad, says) in [
            ("ltv_stiffness", "NAME=LO..HI"),
            ("mass=0.6..1.4", "`mass` is not a factor"),
            ("ltv_stiffness=0.6-1.4", "LO..HI"),
            ("ltv_stiffness=a..1.4", "`a` is not a number"),
            ("ltv_stiffness=1.4..0.6", "0 < LO < HI"),
            ("ltv_stiffness=0..1.4", "0 < LO < HI"),
            ("ltv_stiffness=0.6..inf", "0 < LO < HI"),
        ] {
            let e = bad.parse::<Vary>().unwrap_err().to_string();
            assert!(
                e.contains(says) && e.contains(bad.split('=').next().unwrap().trim()),
                "{bad}: {e}"
            );
        }
        let v: Vary = "ltv_stiffness=0.6..1.4".parse().unwrap();
        assert!(OptimiseSettings::new(vec![v, v], ObjectiveKind::Harm, 9).is_err());
        assert!(OptimiseSettings::new(vec![v], ObjectiveKind::Harm, 2).is_err());
        assert!(OptimiseSettings::new(vec![], ObjectiveKind::Harm, 9).is_err());
        let s = OptimiseSettings::new(vec![v], ObjectiveKind::Deaths, 9).unwrap();
        assert_eq!(s.folder(&[0.85]), "optimise/ltv_stiffness=0.850000");
        assert!(s.setup().validate().is_ok());
    }
}
