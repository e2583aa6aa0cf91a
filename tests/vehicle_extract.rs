//! Model extraction: pulses simulated from a known model at two speeds, a perturbed start model,
//! and the fit recovers the barrier peak force and crush within 2 %.
use crate::common;

use fsm::vehicle::extract::{extract, ExtractOptions, MeasuredPulse};
use fsm::vehicle::model::ModelSpec;
use fsm::vehicle::{pulse_features_with_speed, simulate_barrier, SimOptions, VehicleModel};
use std::fmt::Write;
use std::path::Path;

fn peak(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// (peak barrier force kN, dynamic crush m) of a model at a speed.
fn force_and_crush(m: &VehicleModel, kph: f64) -> (f64, f64) {
    let r = simulate_barrier(m, kph, &SimOptions::default()).unwrap();
    let v = &r.vehicles[0];
    let f = pulse_features_with_speed(&r.t_s, &v.accel_g, v.impact_speed_mps).unwrap();
    (peak(&r.contact_force_kn), f.peak_disp_m)
}

#[test]
fn extraction_recovers_peak_force_and_crush_from_two_tests() {
    let truth = VehicleModel::load(common::project_path("pipelines/vehicles/car.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = SimOptions {
        end_time_s: 0.15,
        ..SimOptions::default()
    };
    let mut pulses = Vec::new();
    for kph in [56.0, 24.0] {
        let r = simulate_barrier(&truth, kph, &opts).unwrap();
        // As a barrier test records them: compartment accelerometer and load-cell wall.
        let mut csv = String::from("t_s,accel_g,barrier_force_kn\n");
        for i in 0..r.t_s.len() {
            let (t, a, f) = (r.t_s[i], r.vehicles[0].accel_g[i], r.contact_force_kn[i]);
            writeln!(csv, "{t},{a},{f}").unwrap();
        }
        let path = dir.path().join(format!("test{kph}.csv"));
        std::fs::write(&path, csv).unwrap();
        pulses.push(MeasuredPulse::from_csv(&path, kph).unwrap());
    }
    let mut spec: ModelSpec = truth.spec.clone();
    for (s, f) in spec
        .springs
        .iter_mut()
        .zip([1.15, 0.85, 1.12, 0.9, 1.1, 0.88])
    {
        for p in s.curve.iter_mut() {
            p[1] *= f;
        }
        s.unload_kn_per_m *= f;
    }
    let start = VehicleModel::from_spec(spec, Path::new("perturbed")).unwrap();
    let fit = extract(&start, &pulses, &ExtractOptions::default()).unwrap();
    println!(
        "cost {} iters {} factors {:?}",
        fit.cost, fit.iterations, fit.spring_factors
    );
    for kph in [56.0, 24.0] {
        let (f0, c0) = force_and_crush(&truth, kph);
        let (fs, cs) = force_and_crush(&start, kph);
        let (f1, c1) = force_and_crush(&fit.model, kph);
        println!("{kph} km/h: force {f0:.1} start {fs:.1} fit {f1:.1} kN; crush {c0:.4} start {cs:.4} fit {c1:.4} m");
        assert!(
            (f1 - f0).abs() < 0.02 * f0,
            "{kph} km/h peak force {f1} vs {f0}"
        );
        assert!((c1 - c0).abs() < 0.02 * c0, "{kph} km/h crush {c1} vs {c0}");
    }
    // The perturbation was large enough to matter, and the residual report is per pulse.
    let (_, c0) = force_and_crush(&truth, 56.0);
    let (_, cs) = force_and_crush(&start, 56.0);
    assert!(
        (cs - c0).abs() > 0.02 * c0,
        "the start must be off: crush {cs} vs {c0}"
    );
    let (f0, _) = force_and_crush(&truth, 24.0);
    let (fs, _) = force_and_crush(&start, 24.0);
    assert!(
        (fs - f0).abs() > 0.02 * f0,
        "the start must be off: force {fs} vs {f0}"
    );
    assert_eq!(fit.residuals.len(), 2);
    for r in &fit.residuals {
        assert!(r.rms_g < 0.02 * r.peak_measured_g, "{r:?}");
    }
}

#[test]
fn measured_pulse_csv_errors_name_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.csv");
    std::fs::write(&p, "t_s,accel_g\n0,0\n0.0001,x\n").unwrap();
    let e = MeasuredPulse::from_csv(&p, 56.0).unwrap_err().to_string();
    assert!(
        e.contains("bad.csv") && e.contains("line 3") && e.contains("`accel_g`"),
        "{e}"
    );
    std::fs::write(&p, "time,accel_g\n0,0\n").unwrap();
    let e = MeasuredPulse::from_csv(&p, 56.0).unwrap_err().to_string();
    assert!(e.contains("no column `t_s`"), "{e}");
    // A short row names the missing column; a non-finite value and an empty file are named too.
    std::fs::write(&p, "t_s,accel_g\n0,0\n0.0001\n").unwrap();
    let e = MeasuredPulse::from_csv(&p, 56.0).unwrap_err().to_string();
    assert!(
        e.contains("bad.csv: line 3, column `accel_g`: missing"),
        "{e}"
    );
    std::fs::write(&p, "t_s,accel_g\n0,0\n0.0001,inf\n").unwrap();
    let e = MeasuredPulse::from_csv(&p, 56.0).unwrap_err().to_string();
    assert!(
        e.contains("bad.csv: line 3, column `accel_g`: `inf` is not a finite number"),
        "{e}"
    );
    std::fs::write(&p, "\n\n").unwrap();
    let e = MeasuredPulse::from_csv(&p, 56.0).unwrap_err().to_string();
    assert!(e.contains("bad.csv: the file is empty"), "{e}");
}
