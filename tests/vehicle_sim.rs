//! Accuracy and invariants of the crash simulation (docs/models.md, "Vehicle models").
use crate::common;
use crate::common::closed_form::{common_velocity_delta_v_mps, SpringMassBarrier};

use fsm::vehicle::simulate::*;
use fsm::vehicle::{cfc_filter, VehicleModel};
use std::path::Path;

fn model(name: &str) -> VehicleModel {
    VehicleModel::load(common::project_path(&format!(
        "pipelines/vehicles/{name}.toml"
    )))
    .unwrap()
}

fn peak(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

fn cfc60_peak(run: &CrashRun, i: usize) -> f64 {
    peak(&cfc_filter(
        &run.vehicles[i].accel_g,
        run.t_s[1] - run.t_s[0],
        60.0,
    ))
}

#[test]
fn linear_spring_barrier_gives_the_closed_form_half_sine() {
    // One 1000 kg mass on one elastic 1000 kN/m spring.
    let problem = SpringMassBarrier {
        mass_kg: 1000.0,
        stiffness_kn_per_m: 1000.0,
        v0_mps: 10.0,
    };
    let m = VehicleModel::from_toml(&problem.model_toml(), Path::new("sdof.toml")).unwrap();
    let v0 = problem.v0_mps;
    let run = simulate_barrier(&m, v0 * 3.6, &SimOptions::default()).unwrap();
    let half = problem.contact_end_s();
    let tr = &run.vehicles[0];
    let amp = problem.peak_g();
    let mut worst = 0.0f64;
    for (t, a) in run.t_s.iter().zip(&tr.accel_g) {
        let exact = problem.accel_g(*t);
        // Samples within one output step of the end of contact straddle the kink.
        if (t - half).abs() > 1.5e-4 {
            worst = worst.max((a - exact).abs());
        }
    }
    assert!(worst < 1e-4 * amp, "max deviation {worst} g of {amp} g");
    let sep = run.separated_at_s.unwrap();
    assert!(
        (sep - half).abs() <= 1.0e-4 + 1e-9,
        "separation {sep} vs {half}"
    );
    let v_end = *tr.velocity_mps.last().unwrap();
    assert!(
        (v_end - problem.rebound_mps()).abs() < 1e-4 * v0,
        "elastic rebound: {v_end}"
    );
    let crush = peak(&tr.disp_m);
    let want = problem.max_crush_m();
    assert!((crush - want).abs() < 1e-5 * want, "crush {crush}");
    assert!(run.energy.max_relative_error() < 1e-6);
}

#[test]
fn halving_the_step_changes_peak_acceleration_by_less_than_half_a_percent() {
    let car = model("car");
    let ltv = model("ltv");
    let coarse = SimOptions::default();
    let fine = SimOptions {
        step_s: coarse.step_s / 2.0,
        ..coarse
    };
    for (label, a, b) in [
        (
            "car barrier 56",
            simulate_barrier(&car, 56.0, &coarse).unwrap(),
            simulate_barrier(&car, 56.0, &fine).unwrap(),
        ),
        (
            "ltv barrier 80",
            simulate_barrier(&ltv, 80.0, &coarse).unwrap(),
            simulate_barrier(&ltv, 80.0, &fine).unwrap(),
        ),
        (
            "car-ltv 78+78",
            simulate_headon(&car, &ltv, 78.0, 78.0, &coarse).unwrap(),
            simulate_headon(&car, &ltv, 78.0, 78.0, &fine).unwrap(),
        ),
    ] {
        for i in 0..a.vehicles.len() {
            let (pa, pb) = (peak(&a.vehicles[i].accel_g), peak(&b.vehicles[i].accel_g));
            assert!(
                (pa - pb).abs() / pb < 0.005,
                "{label} #{i} raw: {pa} vs {pb}"
            );
            let (fa, fb) = (cfc60_peak(&a, i), cfc60_peak(&b, i));
            assert!(
                (fa - fb).abs() / fb < 0.005,
                "{label} #{i} CFC 60: {fa} vs {fb}"
            );
        }
    }
}

#[test]
fn energy_balances_within_half_a_percent() {
    let car = model("car");
    let ltv = model("ltv");
    let o = SimOptions::default();
    let runs = [
        simulate_barrier(&car, 80.0, &o).unwrap(),
        simulate_barrier(&ltv, 24.0, &o).unwrap(),
        simulate_headon(&car, &ltv, 78.0, 78.0, &o).unwrap(),
        simulate_headon(&car, &ltv.scaled(0.85).unwrap(), 58.0, 40.0, &o).unwrap(),
    ];
    for r in &runs {
        let e = &r.energy;
        assert!(e.max_relative_error() < 0.005, "{}", e.max_relative_error());
        // Something was actually dissipated, and the magnifier took its share.
        let last = e.kinetic_j.len() - 1;
        assert!(e.crush_j[last] > 0.3 * e.initial_j);
        assert!(e.rate_j[last] > 0.0);
        assert!(e.kinetic_j[last] < e.initial_j);
    }
}

#[test]
fn head_on_conserves_momentum_and_splits_delta_v_by_inverse_mass() {
    let car = model("car");
    let ltv = model("ltv");
    let o = SimOptions::default();
    for (a, b, va, vb) in [
        (&car, &ltv, 78.0, 78.0),
        (&car, &ltv, 58.0, 58.0),
        (&ltv, &car, 30.0, 70.0),
        (&car, &car, 48.0, 24.0),
    ] {
        let r = simulate_headon(a, b, va, vb, &o).unwrap();
        assert!(r.separated_at_s.is_some(), "the vehicles separate");
        let p0 = r.momentum[0];
        let drift = r
            .momentum
            .iter()
            .map(|p| (p - p0).abs())
            .fold(0.0, f64::max);
        assert!(drift <= 1e-9 * r.momentum_scale, "momentum drift {drift}");
        let dv = |i: usize| {
            let t = &r.vehicles[i];
            t.impact_speed_mps - t.cm_velocity_mps.last().unwrap()
        };
        let ratio = dv(0) / dv(1);
        let inverse_mass = b.total_mass_kg() / a.total_mass_kg();
        assert!(
            (ratio - inverse_mass).abs() < 1e-9 * inverse_mass,
            "{ratio} vs {inverse_mass}"
        );
    }
}

#[test]
fn identical_vehicles_head_on_equal_a_barrier_crash() {
    // By symmetry the interface plane stays put: each vehicle sees a rigid wall.
    let car = model("car");
    let o = SimOptions::default();
    let wall = simulate_barrier(&car, 56.0, &o).unwrap();
    let pair = simulate_headon(&car, &car, 56.0, 56.0, &o).unwrap();
    for i in 0..2 {
        let d = wall.vehicles[0]
            .accel_g
            .iter()
            .zip(&pair.vehicles[i].accel_g)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-6, "vehicle {i}: max difference {d} g");
    }
}

/// The crash-phase delta-V (the severity scale of the case weights) is the velocity change to
/// the common velocity: at the instant the two vehicles' centres of mass move together (the
/// closing speed of the centres of mass crosses zero) each one's change from its impact speed
/// equals the closed form V·m_other/(m_a + m_b); for a barrier it is the impact speed, reached
/// when the vehicle's centre of mass stops.
#[test]
fn crash_phase_delta_v_is_the_change_to_the_common_velocity() {
    use fsm::vehicle::sweep::crash_phase_delta_v_mps;
    let car = model("car");
    let ltv = model("ltv");
    let o = SimOptions::default();
    for (a, b, va, vb) in [(&car, &ltv, 56.0, 56.0), (&ltv, &car, 30.0, 70.0)] {
        let r = simulate_headon(a, b, va, vb, &o).unwrap();
        let (ta, tb) = (&r.vehicles[0], &r.vehicles[1]);
        // Closing speed of the centres of mass (each velocity along its own travel).
        let i = (0..r.t_s.len())
            .find(|&i| ta.cm_velocity_mps[i] + tb.cm_velocity_mps[i] <= 0.0)
            .expect("the vehicles reach a common velocity");
        for (w, t) in [(0, ta), (1, tb)] {
            let sim = t.impact_speed_mps - t.cm_velocity_mps[i];
            let closed = crash_phase_delta_v_mps(&r, w);
            let (m, n) = (t.mass_kg, r.vehicles[1 - w].mass_kg);
            let v = (va + vb) / 3.6;
            assert!((closed - common_velocity_delta_v_mps(v, m, n)).abs() < 1e-9);
            // within the change over one output step of the sampled record
            let step = (t.cm_velocity_mps[i - 1] - t.cm_velocity_mps[i]).abs();
            assert!((sim - closed).abs() <= step + 1e-6, "{sim} vs {closed}");
        }
        // Less than the pulse's whole change, which includes the rebound.
        let whole = ta.impact_speed_mps - ta.cm_velocity_mps.last().unwrap();
        assert!(crash_phase_delta_v_mps(&r, 0) < whole);
    }
    let r = simulate_barrier(&car, 56.0, &o).unwrap();
    assert!((crash_phase_delta_v_mps(&r, 0) - 56.0 / 3.6).abs() < 1e-12);
    assert!(r.vehicles[0].cm_velocity_mps.iter().any(|v| *v <= 0.0));
}
