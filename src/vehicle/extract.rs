//! Model extraction (SISAME's second half): fit a model's spring force levels — and optionally
//! its mass split, at fixed total mass — so that its simulated barrier pulses match one or more
//! measured ones at their test speeds (multi-event extraction: one model, several tests).
//!
//! The parameters are one log force factor per spring (each spring's whole loading curve and
//! unloading slope scale together, so every trial model stays valid) and, with `fit_mass`, the
//! log masses normalised to the start model's total. The cost is, per pulse, the mean squared
//! difference of the CFC 60 compartment decelerations relative to the measured peak², plus the
//! same for the velocity change relative to the measured delta-V² (which pins the energy);
//! Nelder–Mead ([`crate::optim`]) minimises the sum over pulses.

use std::path::{Path, PathBuf};

use super::features::uniform_step;
use super::filter::cfc_filter;
use super::model::{ModelSpec, VehicleModel};
use super::simulate::{simulate_barrier, SimOptions};
use super::{VehicleError, G0};
use crate::delimited::{DelimitedError, FieldProblem, Records};

/// A measured (or reference) barrier pulse: compartment deceleration, t = 0 at first contact.
#[derive(Debug, Clone)]
pub struct MeasuredPulse {
    pub(crate) label: String,
    pub(crate) speed_kph: f64,
    pub(crate) t_s: Vec<f64>,
    /// Deceleration positive, g.
    pub(crate) accel_g: Vec<f64>,
    /// Barrier load-cell force, kN, when the test measured it (column `barrier_force_kn`).
    /// The compartment pulse alone does not separate load paths that reach the barrier from
    /// those that reach the compartment, so the peak barrier force is only identified with it.
    pub(crate) barrier_force_kn: Option<Vec<f64>>,
}

impl MeasuredPulse {
    /// Read a CSV with a header naming columns `t_s` and `accel_g` (deceleration positive), and
    /// optionally `barrier_force_kn`.
    pub fn from_csv(path: &Path, speed_kph: f64) -> Result<Self, VehicleError> {
        let bad = |message: String| VehicleError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let file = Records::read(path).map_err(read_error)?;
        let (header, records) = file
            .records()
            .split_first()
            .ok_or_else(|| bad("the file is empty".into()))?;
        let names = header.texts();
        let col = |want: &str| {
            names.iter().position(|n| *n == want).ok_or_else(|| {
                bad(format!(
                    "no column `{want}` in the header (found: {})",
                    names.join(", ")
                ))
            })
        };
        let (it, ia) = (col("t_s")?, col("accel_g")?);
        let iforce = names.iter().position(|n| *n == "barrier_force_kn");
        let (mut t_s, mut accel_g, mut force) = (Vec::new(), Vec::new(), Vec::new());
        for record in records {
            let get = |i: usize, name: &str| -> Result<f64, VehicleError> {
                let v = file.number(record, i, name).map_err(read_error)?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(read_error(file.field_error(
                        record,
                        name,
                        FieldProblem::NotFinite(v),
                    )))
                }
            };
            t_s.push(get(it, "t_s")?);
            accel_g.push(get(ia, "accel_g")?);
            if let Some(i) = iforce {
                force.push(get(i, "barrier_force_kn")?);
            }
        }
        uniform_step(&t_s).map_err(|e| VehicleError::PulseFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        if !(speed_kph.is_finite() && speed_kph > 0.0) {
            return Err(bad(format!("test speed {speed_kph} km/h must be positive")));
        }
        Ok(MeasuredPulse {
            label: path.display().to_string(),
            speed_kph,
            t_s,
            accel_g,
            barrier_force_kn: iforce.map(|_| force),
        })
    }
}

/// A pulse file's reading error as the vehicle stage's.
fn read_error(e: DelimitedError) -> VehicleError {
    match e {
        DelimitedError::Io { path, source } => VehicleError::Read { path, source },
        DelimitedError::Field { path, field } => VehicleError::Parse {
            path,
            message: field.to_string(),
        },
        DelimitedError::Csv { path, source } => VehicleError::Parse {
            path,
            message: source.to_string(),
        },
    }
}

/// Extraction settings.
#[derive(Debug, Clone)]
pub struct ExtractOptions {
    /// Also fit the mass split (total mass fixed).
    pub(crate) fit_mass: bool,
    pub(crate) max_iters: u64,
    /// Largest integration step; the step used divides the pulses' sample interval.
    pub(crate) max_step_s: f64,
    /// Initial simplex size in log-parameter units.
    pub(crate) initial_step: f64,
    /// Channel class at which simulated and measured pulses are compared. SAE J211/1 gives
    /// CFC 180 for vehicle-structure accelerations used in component analysis (CFC 60 is for
    /// integration and whole-vehicle comparison); the finer class keeps the load-path transients
    /// that tell the springs apart.
    pub(crate) compare_cfc: f64,
    /// Nelder–Mead restarts from the best point with a fresh simplex (a collapsed simplex is
    /// the usual way the method stalls); each runs up to `max_iters`.
    pub(crate) restarts: usize,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        ExtractOptions {
            fit_mass: false,
            max_iters: 600,
            max_step_s: 2e-5,
            initial_step: 0.15,
            restarts: 2,
            compare_cfc: 180.0,
        }
    }
}

/// How well the fitted model reproduces one pulse.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PulseResidual {
    pub(crate) label: String,
    pub(crate) speed_kph: f64,
    /// RMS difference of the decelerations (at the comparison channel class), g.
    pub rms_g: f64,
    pub peak_measured_g: f64,
    pub(crate) peak_fitted_g: f64,
    pub(crate) delta_v_measured_kph: f64,
    pub(crate) delta_v_fitted_kph: f64,
    /// RMS difference of the barrier forces, kN (when measured).
    pub(crate) force_rms_kn: Option<f64>,
}

/// The result of an extraction.
#[derive(Debug, Clone)]
pub struct Extraction {
    pub model: VehicleModel,
    /// Fitted force factor per spring (relative to the start model).
    pub spring_factors: Vec<(String, f64)>,
    pub cost: f64,
    pub iterations: u64,
    pub residuals: Vec<PulseResidual>,
}

/// A measured pulse prepared for comparison.
struct Prepared {
    pulse: MeasuredPulse,
    opts: SimOptions,
    filtered: Vec<f64>,
    dv: Vec<f64>,
    peak: f64,
    dv_total: f64,
    /// Filtered barrier force and its peak, kN.
    force: Option<(Vec<f64>, f64)>,
}

fn cumulative_dv(a_g: &[f64], dt: f64) -> Vec<f64> {
    let mut dv = vec![0.0; a_g.len()];
    for i in 1..dv.len() {
        dv[i] = dv[i - 1] + 0.5 * (a_g[i] + a_g[i - 1]) * G0 * dt;
    }
    dv
}

fn prepare(p: &MeasuredPulse, max_step: f64, cfc: f64) -> Result<Prepared, VehicleError> {
    let dt = uniform_step(&p.t_s)?;
    let k = (dt / max_step).ceil().max(1.0);
    let opts = SimOptions {
        step_s: dt / k,
        output_step_s: dt,
        end_time_s: dt * (p.t_s.len() - 1) as f64,
    };
    let filtered = cfc_filter(&p.accel_g, dt, cfc);
    let dv = cumulative_dv(&filtered, dt);
    let peak = filtered.iter().copied().fold(0.0, f64::max);
    let dv_total = dv.iter().copied().fold(0.0, f64::max);
    if peak <= 0.0 || dv_total <= 0.0 {
        return Err(VehicleError::Extract(format!(
            "pulse {} has no deceleration (is it deceleration positive?)",
            p.label
        )));
    }
    let force = p.barrier_force_kn.as_ref().map(|f| {
        let ff = cfc_filter(f, dt, cfc);
        let peak = ff.iter().copied().fold(0.0, f64::max).max(1e-9);
        (ff, peak)
    });
    Ok(Prepared {
        force,
        pulse: p.clone(),
        opts,
        filtered,
        dv,
        peak,
        dv_total,
    })
}

struct Problem<'a> {
    start: &'a VehicleModel,
    pulses: Vec<Prepared>,
    fit_mass: bool,
    cfc: f64,
}

impl Problem<'_> {
    fn n_springs(&self) -> usize {
        self.start.spec.springs.len()
    }

    fn spec(&self, p: &[f64]) -> ModelSpec {
        let mut s = self.start.spec.clone();
        for (sp, x) in s.springs.iter_mut().zip(p) {
            let f = x.exp();
            for pt in sp.curve.iter_mut() {
                pt[1] *= f;
            }
            sp.unload_kn_per_m *= f;
        }
        if self.fit_mass {
            let z = &p[self.n_springs()..];
            let total = self.start.total_mass_kg();
            let sum: f64 = z.iter().map(|v| v.exp()).sum();
            for (m, v) in s.masses.iter_mut().zip(z) {
                m.kg = total * v.exp() / sum;
            }
        }
        s
    }

    fn model(&self, p: &[f64]) -> Result<VehicleModel, VehicleError> {
        VehicleModel::from_spec(self.spec(p), &self.start.origin)?.scaled(self.start.stiffness)
    }

    /// Per-pulse (cost, residual) of a trial model.
    fn evaluate(&self, m: &VehicleModel) -> Result<Vec<(f64, PulseResidual)>, VehicleError> {
        self.pulses
            .iter()
            .map(|pp| {
                let run = simulate_barrier(m, pp.pulse.speed_kph, &pp.opts)?;
                let sim = cfc_filter(&run.vehicles[0].accel_g, pp.opts.output_step_s, self.cfc);
                let dv = cumulative_dv(&sim, pp.opts.output_step_s);
                let n = sim.len().min(pp.filtered.len());
                let (mut sa, mut sv) = (0.0, 0.0);
                for i in 0..n {
                    sa += (sim[i] - pp.filtered[i]).powi(2);
                    sv += (dv[i] - pp.dv[i]).powi(2);
                }
                let mut cost =
                    sa / n as f64 / pp.peak.powi(2) + sv / n as f64 / pp.dv_total.powi(2);
                let mut force_rms_kn = None;
                if let Some((f, peak)) = &pp.force {
                    let sim = cfc_filter(&run.contact_force_kn, pp.opts.output_step_s, self.cfc);
                    let m = sim.len().min(f.len());
                    let sf: f64 = (0..m).map(|i| (sim[i] - f[i]).powi(2)).sum();
                    cost += sf / m as f64 / peak.powi(2);
                    force_rms_kn = Some((sf / m as f64).sqrt());
                }
                let residual = PulseResidual {
                    label: pp.pulse.label.clone(),
                    speed_kph: pp.pulse.speed_kph,
                    rms_g: (sa / n as f64).sqrt(),
                    peak_measured_g: pp.peak,
                    peak_fitted_g: sim.iter().copied().fold(0.0, f64::max),
                    delta_v_measured_kph: pp.dv_total * 3.6,
                    delta_v_fitted_kph: dv.iter().copied().fold(0.0, f64::max) * 3.6,
                    force_rms_kn,
                };
                Ok((cost, residual))
            })
            .collect()
    }
}

impl Problem<'_> {
    /// The summed pulse cost at log-parameters `p`.
    fn cost(&self, p: &[f64]) -> f64 {
        // A trial outside the valid model space is simply a bad point for the simplex.
        match self.model(p).and_then(|m| self.evaluate(&m)) {
            Ok(rows) => rows.iter().map(|r| r.0).sum(),
            Err(_) => f64::MAX / 4.0,
        }
    }
}

/// Fit `start` to `pulses`.
pub fn extract(
    start: &VehicleModel,
    pulses: &[MeasuredPulse],
    opts: &ExtractOptions,
) -> Result<Extraction, VehicleError> {
    if pulses.is_empty() {
        return Err(VehicleError::Extract("no pulses to fit".into()));
    }
    let prepared = pulses
        .iter()
        .map(|p| prepare(p, opts.max_step_s, opts.compare_cfc))
        .collect::<Result<Vec<_>, _>>()?;
    let problem = Problem {
        start,
        pulses: prepared,
        fit_mass: opts.fit_mass,
        cfc: opts.compare_cfc,
    };
    let mut best = vec![0.0; problem.n_springs()];
    if opts.fit_mass {
        best.extend(start.spec.masses.iter().map(|m| m.kg.ln()));
    }
    let mut cost = f64::INFINITY;
    let mut iterations = 0;
    for round in 0..=opts.restarts {
        let setup = crate::optim::NelderMeadSetup {
            steps: vec![opts.initial_step / (1 + round) as f64; best.len()],
            start: best.clone(),
            sd_tolerance: 1e-10,
            max_iters: opts.max_iters,
        };
        let found = crate::optim::nelder_mead(|p| problem.cost(p), &setup)
            .map_err(|e| VehicleError::Solver(e.into()))?;
        if found.cost < cost {
            cost = found.cost;
            best = found.point;
        }
        iterations += found.iterations;
    }
    let mut model = VehicleModel::from_spec(problem.spec(&best), &PathBuf::from("<extracted>"))?;
    model.spec.source = format!(
        "extracted by fsm from {} (start model {})",
        pulses
            .iter()
            .map(|p| format!("{} @ {} km/h", p.label, p.speed_kph))
            .collect::<Vec<_>>()
            .join(", "),
        start.origin.display()
    );
    let residuals = problem
        .evaluate(&model.scaled(start.stiffness)?)?
        .into_iter()
        .map(|r| r.1)
        .collect();
    let spring_factors = start
        .spec
        .springs
        .iter()
        .zip(&best)
        .map(|(s, x)| (s.name.clone(), x.exp()))
        .collect();
    Ok(Extraction {
        model,
        spring_factors,
        cost,
        iterations,
        residuals,
    })
}
