//! Forward simulation: one vehicle into a rigid barrier, or two vehicles head-on meeting at a
//! massless interface plane placed, every step, where the two front-end forces balance.
//!
//! Integration is velocity Verlet (second order, symplectic for the elastic part) with a fixed
//! step; the deflection rate that feeds the dynamic magnifier is the backward difference over the
//! step. Each vehicle is integrated in its own coordinate (positive toward the other party), so a
//! trace reads the same whether the vehicle met a wall or another vehicle. Energy is accounted in
//! closed form per spring (stored = F²/2k_u, crush = loop area) plus the integrated work of the
//! rate term, so the energy balance is an independent check of the integrator.

use super::model::{Node, VehicleModel};
use super::spring::SpringState;
use super::{InvalidSpec, VehicleError, G0};

/// Integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Integration step, s.
    pub step_s: f64,
    /// Sampling interval of the recorded traces, s (a whole number of steps).
    pub output_step_s: f64,
    /// Length of the record, s; the integration stops earlier once the vehicles have separated
    /// and every spring has unloaded, and the record is continued at constant velocity.
    pub end_time_s: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            step_s: 1.0e-5,
            output_step_s: 1.0e-4,
            end_time_s: 0.2,
        }
    }
}

impl SimOptions {
    /// Steps per output sample, or why the options are unusable.
    pub(crate) fn validate(&self) -> Result<usize, InvalidSpec> {
        if !(self.step_s.is_finite() && self.step_s > 0.0 && self.step_s <= 1e-3) {
            return Err(InvalidSpec(format!(
                "step_s = {} must be in (0, 1e-3] s",
                self.step_s
            )));
        }
        let ratio = self.output_step_s / self.step_s;
        let r = ratio.round();
        if !(r >= 1.0 && (ratio - r).abs() < 1e-6 * r) {
            return Err(InvalidSpec(format!(
                "output_step_s = {} must be a whole multiple of step_s = {}",
                self.output_step_s, self.step_s
            )));
        }
        if !(self.end_time_s.is_finite() && self.end_time_s >= 2.0 * self.output_step_s) {
            return Err(InvalidSpec(format!(
                "end_time_s = {} must cover at least two output samples",
                self.end_time_s
            )));
        }
        if self.end_time_s / self.step_s > 1e8 {
            return Err(InvalidSpec("end_time_s / step_s exceeds 1e8 steps".into()));
        }
        Ok(r as usize)
    }
}

/// One vehicle's recorded response, sampled every `output_step_s`.
#[derive(Debug, Clone)]
pub struct VehicleTrace {
    pub(crate) model: String,
    pub mass_kg: f64,
    pub subject_mass_kg: f64,
    pub impact_speed_mps: f64,
    /// Occupant-compartment acceleration, g, deceleration positive (unfiltered).
    pub accel_g: Vec<f64>,
    /// Compartment velocity along the vehicle's direction of travel, m/s (ground frame).
    pub velocity_mps: Vec<f64>,
    /// Compartment displacement along the direction of travel since first contact, m.
    pub disp_m: Vec<f64>,
    /// Velocity of the vehicle's centre of mass (total momentum / total mass), m/s.
    pub cm_velocity_mps: Vec<f64>,
    /// Largest crush reached by each spring, m (in model order).
    pub(crate) spring_max_crush_m: Vec<f64>,
}

/// Energy terms of the whole system at each sample, J.
#[derive(Debug, Clone, Default)]
pub struct EnergyTrace {
    pub initial_j: f64,
    pub kinetic_j: Vec<f64>,
    /// Recoverable elastic energy in the springs.
    pub(crate) stored_j: Vec<f64>,
    /// Dissipated by crush (hysteresis loops), closed form.
    pub crush_j: Vec<f64>,
    /// Dissipated by the dynamic magnifier's rate term (integrated).
    pub rate_j: Vec<f64>,
}

impl EnergyTrace {
    /// Largest |kinetic + stored + dissipated − initial| / initial over the record.
    pub fn max_relative_error(&self) -> f64 {
        (0..self.kinetic_j.len())
            .map(|i| {
                (self.kinetic_j[i] + self.stored_j[i] + self.crush_j[i] + self.rate_j[i]
                    - self.initial_j)
                    .abs()
                    / self.initial_j
            })
            .fold(0.0, f64::max)
    }
}

/// A simulated crash: sample times, one trace per vehicle (subject first), and the invariants.
#[derive(Debug, Clone)]
pub struct CrashRun {
    pub t_s: Vec<f64>,
    pub vehicles: Vec<VehicleTrace>,
    /// Force between the first vehicle and the barrier or interface, kN.
    pub contact_force_kn: Vec<f64>,
    pub energy: EnergyTrace,
    /// Total momentum in the first vehicle's direction, kg·m/s.
    pub momentum: Vec<f64>,
    /// Σ |initial momentum| (the scale of the momentum check), kg·m/s.
    pub momentum_scale: f64,
    /// When the vehicles separated with every spring unloaded; `None` if still in contact at
    /// the end of the record.
    pub separated_at_s: Option<f64>,
}

/// One vehicle during integration.
struct Body<'m> {
    model: &'m VehicleModel,
    x: Vec<f64>,
    v: Vec<f64>,
    acc: Vec<f64>,
    state: Vec<SpringState>,
    delta: Vec<f64>,
    /// Static and applied force of each link at the current step, N.
    fs: Vec<f64>,
    fa: Vec<f64>,
    rate_work: f64,
    v0: f64,
    /// 1 / mass of each mass (a multiplication a step instead of a division).
    inv_mass: Vec<f64>,
    /// The links whose front is the barrier or interface.
    barrier_links: Vec<usize>,
}

impl<'m> Body<'m> {
    fn new(model: &'m VehicleModel, v0: f64) -> Self {
        let n = model.n_masses();
        let l = model.links.len();
        Body {
            model,
            x: vec![0.0; n],
            v: vec![v0; n],
            acc: vec![0.0; n],
            state: vec![SpringState::default(); l],
            delta: vec![0.0; l],
            fs: vec![0.0; l],
            fa: vec![0.0; l],
            rate_work: 0.0,
            v0,
            inv_mass: model.mass_kg.iter().map(|m| 1.0 / m).collect(),
            barrier_links: (0..l)
                .filter(|&li| model.links[li].front == Node::Barrier)
                .collect(),
        }
    }

    fn deflection(&self, li: usize, wall: f64) -> f64 {
        let link = &self.model.links[li];
        let front = match link.front {
            Node::Mass(j) => self.x[j],
            Node::Barrier => wall,
        };
        self.x[link.rear] - front
    }

    /// Σ force of the barrier springs with the wall at `wall`, without changing any state.
    fn wall_force(&self, wall: f64, dt: f64) -> f64 {
        let inv_dt = 1.0 / dt;
        let mut sum = 0.0;
        for &li in &self.barrier_links {
            let link = &self.model.links[li];
            let d = self.x[link.rear] - wall;
            let rate = (d - self.delta[li]) * inv_dt;
            sum += link.spring.force(&self.state[li], d, rate).0;
        }
        sum
    }

    /// [`Body::wall_force`] (the same value to the bit) and its derivative in the wall
    /// position (≤ 0: the springs shorten as the wall moves toward the body's front).
    fn wall_force_slope(&self, wall: f64, dt: f64) -> (f64, f64) {
        let inv_dt = 1.0 / dt;
        let (mut sum, mut slope) = (0.0, 0.0);
        for &li in &self.barrier_links {
            let link = &self.model.links[li];
            let d = self.x[link.rear] - wall;
            let rate = (d - self.delta[li]) * inv_dt;
            let (f, k) = link.spring.force_slope(&self.state[li], d, rate, inv_dt);
            sum += f;
            slope -= k;
        }
        (sum, slope)
    }

    /// Wall positions beyond which no barrier spring can carry load: (for this body, the
    /// smallest wall position giving zero force).
    fn free_wall(&self) -> f64 {
        self.model
            .links
            .iter()
            .filter(|l| l.front == Node::Barrier)
            .map(|l| self.x[l.rear] - l.spring.gap)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Evaluate every spring with the wall at `wall` (barrier forces multiplied by
    /// `wall_scale`), commit the spring histories and set the accelerations. Returns the total
    /// barrier force.
    fn apply(&mut self, wall: f64, wall_scale: f64, dt: f64) -> f64 {
        self.acc.iter_mut().for_each(|a| *a = 0.0);
        let inv_dt = 1.0 / dt;
        let mut contact = 0.0;
        for li in 0..self.model.links.len() {
            let link = &self.model.links[li];
            let d = self.deflection(li, wall);
            let rate = (d - self.delta[li]) * inv_dt;
            let (mut f, fs) = link.spring.force(&self.state[li], d, rate);
            if link.front == Node::Barrier {
                f *= wall_scale;
                contact += f;
            }
            // Trapezoidal work of the part of the force beyond the static curve.
            let dyn_old = self.fa[li] - self.fs[li];
            self.rate_work += 0.5 * (dyn_old + (f - fs)) * (d - self.delta[li]);
            link.spring.commit_loaded(&mut self.state[li], d, fs);
            self.delta[li] = d;
            self.fs[li] = fs;
            self.fa[li] = f;
            self.acc[link.rear] -= f;
            if let Node::Mass(j) = link.front {
                self.acc[j] += f;
            }
        }
        for (a, im) in self.acc.iter_mut().zip(&self.inv_mass) {
            *a *= im;
        }
        contact
    }

    fn kick(&mut self, dt: f64) {
        for (v, a) in self.v.iter_mut().zip(&self.acc) {
            *v += 0.5 * dt * a;
        }
    }

    fn drift(&mut self, dt: f64) {
        for (x, v) in self.x.iter_mut().zip(&self.v) {
            *x += dt * v;
        }
    }

    fn momentum(&self) -> f64 {
        self.v
            .iter()
            .zip(&self.model.mass_kg)
            .map(|(v, m)| v * m)
            .sum()
    }

    fn kinetic(&self) -> f64 {
        self.v
            .iter()
            .zip(&self.model.mass_kg)
            .map(|(v, m)| 0.5 * m * v * v)
            .sum()
    }

    fn stored(&self) -> f64 {
        self.model
            .links
            .iter()
            .zip(&self.fs)
            .map(|(l, fs)| l.spring.stored(*fs))
            .sum()
    }

    fn crushed(&self) -> f64 {
        self.model
            .links
            .iter()
            .zip(&self.state)
            .map(|(l, s)| l.spring.crush_dissipated(s))
            .sum()
    }

    /// No spring carries load, and no internal spring that is closing would take load again
    /// within `time_left` (nothing acts, so every mass keeps its velocity).
    fn internally_free(&self, time_left: f64) -> bool {
        self.fa.iter().all(|f| *f == 0.0)
            && self
                .model
                .links
                .iter()
                .enumerate()
                .all(|(li, l)| match l.front {
                    Node::Mass(j) => {
                        let closing = self.v[l.rear] - self.v[j];
                        closing <= 0.0
                            || l.spring.engage_deflection(&self.state[li]) - self.delta[li]
                                > closing * time_left
                    }
                    Node::Barrier => true,
                })
    }

    /// Fastest approach of a barrier-spring mass toward the wall, m/s.
    fn approach_speed(&self) -> f64 {
        self.model
            .links
            .iter()
            .filter(|l| l.front == Node::Barrier)
            .map(|l| self.v[l.rear])
            .fold(f64::NEG_INFINITY, f64::max)
    }

    fn finite(&self) -> bool {
        self.x.iter().chain(&self.v).all(|z| z.is_finite())
    }
}

/// Recording buffers of one body.
struct Recorder {
    trace: VehicleTrace,
}

impl Recorder {
    fn new(b: &Body, n: usize) -> Self {
        Recorder {
            trace: VehicleTrace {
                model: b.model.name().to_string(),
                mass_kg: b.model.total_mass_kg(),
                subject_mass_kg: b.model.subject_mass_kg(),
                impact_speed_mps: b.v0,
                accel_g: Vec::with_capacity(n),
                velocity_mps: Vec::with_capacity(n),
                disp_m: Vec::with_capacity(n),
                cm_velocity_mps: Vec::with_capacity(n),
                spring_max_crush_m: Vec::new(),
            },
        }
    }

    fn push(&mut self, b: &Body) {
        let s = b.model.subject;
        let t = &mut self.trace;
        // `+ 0.0` turns −0 into 0 for the written tables.
        t.accel_g.push(-b.acc[s] / G0 + 0.0);
        t.velocity_mps.push(b.v[s]);
        t.disp_m.push(b.x[s]);
        t.cm_velocity_mps.push(b.momentum() / t.mass_kg);
    }
}

/// What the first body hits: the rigid barrier, or the second body head-on.
#[derive(Debug, Clone, Copy)]
enum Setup {
    Barrier,
    HeadOn,
}

/// Impact speeds the model is meant for, km/h, each vehicle's own: its crush curves are
/// calibrated on barrier tests up to 64 km/h and extrapolated beyond, and at 200 km/h a car's
/// crush already exceeds its length, so faster "crashes" would be numbers without meaning
/// (the integrator itself stays energy-consistent far beyond).
pub(crate) const SPEED_RANGE_KPH: std::ops::RangeInclusive<f64> = 0.0..=200.0;

/// An impact speed outside [`SPEED_RANGE_KPH`]; `what` names it (a flag, a setting).
#[derive(Debug, thiserror::Error)]
#[error("{what} {kph} km/h is outside the model's range {lo}–{hi} km/h", lo = SPEED_RANGE_KPH.start(), hi = SPEED_RANGE_KPH.end())]
pub struct SpeedOutOfRange {
    pub(crate) what: String,
    pub(crate) kph: f64,
}

/// A vehicle's impact speed in km/h is in [`SPEED_RANGE_KPH`] (`what` names it in the error).
pub(crate) fn check_speed_kph(what: &str, kph: f64) -> Result<(), SpeedOutOfRange> {
    if kph.is_finite() && SPEED_RANGE_KPH.contains(&kph) {
        Ok(())
    } else {
        Err(SpeedOutOfRange {
            what: what.to_string(),
            kph,
        })
    }
}

fn check_speeds(models: &[&VehicleModel], kph: &[f64]) -> Result<(), VehicleError> {
    for (m, v) in models.iter().zip(kph) {
        check_speed_kph("impact speed", *v).map_err(|source| VehicleError::Speed {
            model: m.name().to_string(),
            source,
        })?;
    }
    Ok(())
}

/// One vehicle into a rigid barrier at `speed_kph`.
pub fn simulate_barrier(
    model: &VehicleModel,
    speed_kph: f64,
    opts: &SimOptions,
) -> Result<CrashRun, VehicleError> {
    check_speeds(&[model], &[speed_kph])?;
    run(
        vec![Body::new(model, speed_kph / 3.6)],
        Setup::Barrier,
        opts,
    )
}

/// Vehicles `a` and `b` head-on, each at its own speed (closing speed = the sum).
pub fn simulate_headon(
    a: &VehicleModel,
    b: &VehicleModel,
    speed_a_kph: f64,
    speed_b_kph: f64,
    opts: &SimOptions,
) -> Result<CrashRun, VehicleError> {
    check_speeds(&[a, b], &[speed_a_kph, speed_b_kph])?;
    run(
        vec![
            Body::new(a, speed_a_kph / 3.6),
            Body::new(b, speed_b_kph / 3.6),
        ],
        Setup::HeadOn,
        opts,
    )
}

fn run(mut bodies: Vec<Body>, setup: Setup, opts: &SimOptions) -> Result<CrashRun, VehicleError> {
    let name = bodies
        .iter()
        .map(|b| b.model.name())
        .collect::<Vec<_>>()
        .join(" vs ");
    let fail = |message: String| VehicleError::Simulation {
        model: name.clone(),
        message,
    };
    let per_sample = opts.validate().map_err(|source| VehicleError::SimOptions {
        model: name.clone(),
        source,
    })?;
    for b in &bodies {
        if !(b.v0.is_finite() && b.v0 >= 0.0) {
            return Err(fail(format!("impact speed {} m/s must be ≥ 0", b.v0)));
        }
    }
    let dt = opts.step_s;
    let n_samples = (opts.end_time_s / opts.output_step_s).round() as usize + 1;
    let n_steps = (n_samples - 1) * per_sample;

    let sign = [1.0, -1.0];
    let momentum_scale: f64 = bodies.iter().map(|b| b.momentum().abs()).sum();
    let initial_j: f64 = bodies.iter().map(|b| b.kinetic()).sum();
    if initial_j <= 0.0 {
        return Err(fail("no kinetic energy: every impact speed is zero".into()));
    }
    let mut rec: Vec<Recorder> = bodies.iter().map(|b| Recorder::new(b, n_samples)).collect();
    let mut t_s = Vec::with_capacity(n_samples);
    let mut contact_force_kn = Vec::with_capacity(n_samples);
    let mut momentum = Vec::with_capacity(n_samples);
    let mut energy = EnergyTrace {
        initial_j,
        ..Default::default()
    };
    let mut plane = Plane::default();
    let mut separated_at_s = None;

    let mut record = |bodies: &[Body], rec: &mut [Recorder], t: f64, contact: f64| {
        t_s.push(t);
        contact_force_kn.push(contact / 1000.0);
        momentum.push(bodies.iter().zip(sign).map(|(b, s)| s * b.momentum()).sum());
        energy
            .kinetic_j
            .push(bodies.iter().map(|b| b.kinetic()).sum());
        energy
            .stored_j
            .push(bodies.iter().map(|b| b.stored()).sum());
        energy
            .crush_j
            .push(bodies.iter().map(|b| b.crushed()).sum());
        energy.rate_j.push(bodies.iter().map(|b| b.rate_work).sum());
        for (r, b) in rec.iter_mut().zip(bodies) {
            r.push(b);
        }
    };
    record(&bodies, &mut rec, 0.0, 0.0);
    let mut n_recorded = 1;

    let mut step = 0;
    // steps until the next recorded sample (a countdown, not a modulo every step)
    let mut until_sample = per_sample;
    while step < n_steps {
        step += 1;
        until_sample -= 1;
        let at_sample = until_sample == 0;
        if at_sample {
            until_sample = per_sample;
        }
        for b in bodies.iter_mut() {
            b.kick(dt);
            b.drift(dt);
        }
        let contact = apply_contact(&mut bodies, setup, &mut plane, dt);
        for b in bodies.iter_mut() {
            b.kick(dt);
        }
        // a non-finite state stays non-finite: testing it on the recorded samples (and at the
        // end) finds it within one sample, without a test every step
        if (at_sample || step == n_steps) && !bodies.iter().all(|b| b.finite()) {
            return Err(fail(format!(
                "state became non-finite by t = {:.6} s",
                step as f64 * dt
            )));
        }
        if at_sample {
            record(&bodies, &mut rec, step as f64 * dt, contact);
            n_recorded += 1;
        }
        // separation ends the integration only on a recorded sample: test it only there
        if at_sample && separated(&bodies, setup, (n_steps - step) as f64 * dt) {
            separated_at_s = Some(step as f64 * dt);
            break;
        }
    }
    // After separation nothing acts: continue the record at constant velocity.
    let t_out = opts.output_step_s;
    let mut k = n_recorded;
    while k < n_samples {
        for b in bodies.iter_mut() {
            b.acc.iter_mut().for_each(|a| *a = 0.0);
            b.drift(t_out);
        }
        record(&bodies, &mut rec, k as f64 * t_out, 0.0);
        k += 1;
    }
    let vehicles = rec
        .into_iter()
        .zip(&bodies)
        .map(|(mut r, b)| {
            r.trace.spring_max_crush_m = b.state.iter().map(|s| s.e_max).collect();
            r.trace
        })
        .collect();
    Ok(CrashRun {
        t_s,
        vehicles,
        contact_force_kn,
        energy,
        momentum,
        momentum_scale,
        separated_at_s,
    })
}

/// The interface plane of a head-on between steps: where it balanced last, and how far it moved
/// in that step (the start of the next search is the plane carried on by that move).
#[derive(Debug, Clone, Copy, Default)]
struct Plane {
    at: f64,
    moved: f64,
}

/// The contact forces of one step, applied to the bodies: the barrier's on the one body, or
/// the two front ends' at the interface `plane` (moved to where they balance). Returns the
/// contact force on the first body, N.
fn apply_contact(bodies: &mut [Body], setup: Setup, plane: &mut Plane, dt: f64) -> f64 {
    match setup {
        Setup::Barrier => bodies[0].apply(0.0, 1.0, dt),
        Setup::HeadOn => {
            let (a, b) = bodies.split_at_mut(1);
            let (a, b) = (&mut a[0], &mut b[0]);
            let (p, fa, fb) = balance_plane(a, b, plane.at + plane.moved, dt);
            plane.moved = p - plane.at;
            plane.at = p;
            // Apply exactly equal and opposite interface forces: the root finder leaves a
            // residual near rounding, and momentum must be conserved to rounding.
            let target = 0.5 * (fa + fb);
            let sa = if fa > 0.0 { target / fa } else { 0.0 };
            let sb = if fb > 0.0 { target / fb } else { 0.0 };
            let ca = a.apply(p, sa, dt);
            b.apply(-p, sb, dt);
            ca
        }
    }
}

/// Whether the crash is over: every body free of its springs for the `time_left`, and the
/// bodies no longer approaching the barrier or each other.
fn separated(bodies: &[Body], setup: Setup, time_left: f64) -> bool {
    bodies.iter().all(|b| b.internally_free(time_left))
        && match setup {
            Setup::Barrier => bodies[0].approach_speed() <= 0.0,
            Setup::HeadOn => bodies[0].approach_speed() + bodies[1].approach_speed() <= 0.0,
        }
}

/// Position of the interface plane (in `a`'s coordinate; `b` sees it at the negative) where the
/// two front-end forces balance, with the two forces there. Both forces are monotone in the
/// plane position (a's falls, b's rises), so the root is bracketed between the positions where
/// either side goes slack. The search starts from `start`, in a run the last step's root carried
/// on by that step's move (the plane moves smoothly, so that start is off by about its change
/// of speed times the step). Newton steps on the springs' own slopes
/// ([`Body::wall_force_slope`]) from there meet the tolerance after 1.2 steps on average (a
/// 58 km/h car–LTV head-on: 2.2 evaluations a step, against 3.6 for the bracket search alone).
/// Where they stall at a kink, a bracket grown outward from the start, first by a
/// [`BRACKET_FIRST_SHARE`] of one step's travel of the fronts, is a few billionths of
/// [`lo`, `hi`] wide, and Illinois regula falsi closes it in one or two evaluations.
fn balance_plane(a: &Body, b: &Body, start: f64, dt: f64) -> (f64, f64, f64) {
    // a carries no load for p ≥ hi; b carries none for p ≤ lo (b's wall is at −p).
    let hi = a.free_wall();
    let lo = -b.free_wall();
    // The forces at the last position evaluated: the root is almost always the last one.
    let last = std::cell::Cell::new((f64::NAN, 0.0, 0.0));
    let forces = |p: f64| {
        let (x, fa, fb) = last.get();
        if x == p {
            return (fa, fb);
        }
        let (fa, fb) = (a.wall_force(p, dt), b.wall_force(-p, dt));
        last.set((p, fa, fb));
        (fa, fb)
    };
    let at = |p: f64| {
        let (fa, fb) = forces(p);
        (p, fa, fb)
    };
    if lo >= hi {
        // The fronts do not overlap: no force either side; keep the plane where it was.
        return at(start.clamp(hi, lo));
    }
    let g = |p: f64| {
        let (fa, fb) = forces(p);
        fa - fb
    };
    let p0 = start.clamp(lo, hi);
    // g and its slope: the forces' own slopes in the plane position (b's wall is at −p, so
    // its slope enters with the sign turned twice).
    let with_slope = |p: f64| {
        let (fa, sa) = a.wall_force_slope(p, dt);
        let (fb, sb) = b.wall_force_slope(-p, dt);
        last.set((p, fa, fb));
        (fa, fb, sa + sb)
    };
    let (fa, fb, dg) = with_slope(p0);
    let gp = fa - fb;
    if gp == 0.0 {
        return at(p0);
    }
    // The tolerance is relative to the interface force itself, not to the residuals at the
    // bracket's ends (which shrink with the bracket).
    let scale = fa.max(fb);
    // Newton steps first: inside one segment of every curve each force is its static line
    // times the linear magnifier, a quadratic in p, and the carried-on start is close, so one
    // or two steps meet the tolerance. A kink between (a segment's end, a spring engaging or
    // going slack) can stall them: then the bracket search below starts again from p0.
    // The rate term makes g so steep (about 1e9 N/m) that one ulp of p can move it by more
    // than the tolerance: a step below the bracket search's own width criterion ends the
    // search at the point it would start from.
    let (mut x, mut fx, mut dgx) = (p0, (fa, fb), dg);
    for _ in 0..NEWTON_STEPS {
        // a flat or NaN slope (every spring slack or floored) leaves it to the bracket search
        if dgx.is_nan() || dgx >= 0.0 {
            break;
        }
        let step = (fx.0 - fx.1) / dgx;
        if step.abs() <= 1e-15 * (1.0 + x.abs()) && x > lo && x < hi {
            return (x, fx.0, fx.1);
        }
        let nx = (x - step).clamp(lo, hi);
        if nx == x {
            break;
        }
        let (fa, fb, d) = with_slope(nx);
        let g_new = fa - fb;
        if g_new == 0.0 || g_new.abs() <= 1e-13 * scale {
            return (nx, fa, fb);
        }
        (x, fx, dgx) = (nx, (fa, fb), d);
    }
    // Grow a bracket from p0 toward the root (g falls with p: the root lies above p0 where
    // g(p0) > 0).
    let up = gp > 0.0;
    // A side slack at p0 may stay slack over the whole span (the fronts parting): then the
    // span's end answers at once.
    if !up && fa == 0.0 && g(lo) <= 0.0 {
        return at(lo);
    }
    if up && fb == 0.0 && g(hi) >= 0.0 {
        return at(hi);
    }
    let mut h = BRACKET_FIRST_SHARE * (a.approach_speed().abs() + b.approach_speed().abs()) * dt
        + BRACKET_FLOOR_M;
    let (mut x0, mut g0, mut x1, mut g1) = (p0, gp, p0, gp);
    loop {
        let x = if up { p0 + h } else { p0 - h };
        if up && x >= hi {
            (x1, g1) = (hi, g(hi));
            if g1 >= 0.0 {
                return at(hi);
            }
            break;
        }
        if !up && x <= lo {
            (x0, g0) = (lo, g(lo));
            if g0 <= 0.0 {
                return at(lo);
            }
            break;
        }
        let gx = g(x);
        if up {
            if gx <= 0.0 {
                (x1, g1) = (x, gx);
                break;
            }
            (x0, g0) = (x, gx);
        } else {
            if gx >= 0.0 {
                (x0, g0) = (x, gx);
                break;
            }
            (x1, g1) = (x, gx);
        }
        h *= BRACKET_GROWTH;
    }
    if g0 == 0.0 {
        return at(x0);
    }
    if g1 == 0.0 {
        return at(x1);
    }
    at(illinois(&g, (x0, g0), (x1, g1), scale))
}

/// Newton steps tried before the bracket search.
const NEWTON_STEPS: usize = 3;

/// The first step of the bracket search as a share of one step's travel of the fronts: the
/// carried-on start is off by far less than a step's travel.
const BRACKET_FIRST_SHARE: f64 = 1.0 / 256.0;
/// Smallest first step of the bracket search, m (fronts at rest).
const BRACKET_FLOOR_M: f64 = 1e-9;
/// Factor by which the bracket search's step grows.
const BRACKET_GROWTH: f64 = 4.0;

/// The root of a decreasing `g` inside the bracket x0 < x1 with g(x0) > 0 > g(x1), to about
/// 1e-13 of the force `scale` (Illinois regula falsi).
fn illinois(
    g: &impl Fn(f64) -> f64,
    (mut x0, mut g0): (f64, f64),
    (mut x1, mut g1): (f64, f64),
    scale: f64,
) -> f64 {
    let mut side = 0i8;
    for _ in 0..200 {
        let mut x = (x0 * g1 - x1 * g0) / (g1 - g0);
        if !(x > x0 && x < x1) {
            x = 0.5 * (x0 + x1);
        }
        let gx = g(x);
        if gx == 0.0 || gx.abs() <= 1e-13 * scale || (x1 - x0) <= 1e-15 * (1.0 + x.abs()) {
            return x;
        }
        if gx < 0.0 {
            x1 = x;
            g1 = gx;
            if side == -1 {
                g0 *= 0.5;
            }
            side = -1;
        } else {
            x0 = x;
            g0 = gx;
            if side == 1 {
                g1 *= 0.5;
            }
            side = 1;
        }
    }
    0.5 * (x0 + x1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::sweep::{CAR_TOML, LTV_TOML};
    use std::path::Path;

    fn model(text: &str) -> VehicleModel {
        VehicleModel::from_toml(text, Path::new("embedded")).expect("embedded model")
    }

    /// The warm-started plane is the root of the force balance wherever the search starts:
    /// from the last step's plane, from either end of the span, from a point far off. Checked
    /// at every 50th step of a car–LTV head-on, against the interface force.
    #[test]
    fn the_plane_balances_the_fronts_from_any_start() {
        let (car, ltv) = (model(CAR_TOML), model(LTV_TOML));
        let mut bodies = vec![Body::new(&car, 58.0 / 3.6), Body::new(&ltv, 58.0 / 3.6)];
        let dt = 1e-5;
        let mut plane = Plane::default();
        let mut checked = 0;
        for step in 1..=12_000 {
            for b in bodies.iter_mut() {
                b.kick(dt);
                b.drift(dt);
            }
            if step % 50 == 0 {
                let (a, b) = (&bodies[0], &bodies[1]);
                let (lo, hi) = (-b.free_wall(), a.free_wall());
                if lo < hi {
                    let last = plane.at + plane.moved;
                    for start in [
                        last,
                        plane.at,
                        lo,
                        hi,
                        0.5 * (lo + hi),
                        last + 1.0,
                        last - 1.0,
                    ] {
                        let (p, fa_found, fb_found) = balance_plane(a, b, start, dt);
                        assert!((lo..=hi).contains(&p), "plane {p} outside [{lo}, {hi}]");
                        let (fa, fb) = (a.wall_force(p, dt), b.wall_force(-p, dt));
                        // the forces it returns are the forces at the plane it returns
                        assert_eq!((fa_found, fb_found), (fa, fb));
                        // from the last plane the tolerance is the interface force's; from
                        // elsewhere, the larger force at the start
                        let scale = if start == last || start == plane.at {
                            fa.max(fb)
                        } else {
                            let s = start.clamp(lo, hi);
                            a.wall_force(s, dt).max(b.wall_force(-s, dt))
                        }
                        .max(1.0);
                        // the rate term makes the balance steep in p: where the residual is
                        // not small, the sign must change within a few ulps of p
                        let g = |x: f64| a.wall_force(x, dt) - b.wall_force(-x, dt);
                        let eps = 1e-14 * (1.0 + p.abs());
                        let balanced = (fa - fb).abs() <= 1e-12 * scale
                            || (g(p - eps) >= 0.0 && g(p + eps) <= 0.0);
                        // a slack end is a root only where the other side is slack there too
                        let slack_end = (p == lo && fa <= fb) || (p == hi && fb <= fa);
                        assert!(
                            balanced || slack_end,
                            "step {step}, start {start}: fa {fa} N, fb {fb} N at {p}"
                        );
                    }
                    checked += 1;
                }
            }
            let _ = apply_contact(&mut bodies, Setup::HeadOn, &mut plane, dt);
            for b in bodies.iter_mut() {
                b.kick(dt);
            }
        }
        assert!(checked > 100, "only {checked} steps in contact");
    }
}
