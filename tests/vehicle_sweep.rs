//! The sweep: 5 simulations a speed (2 barrier, 3 head-on pairs) → 6 subject pulses a speed
//! keyed as the grid lists them, and its tables.
use crate::common;

use fsm::domain::{GridLevels, Mode, Partner, VehicleClass};
use fsm::vehicle::{run_sweep, VehicleSettings};
use indicatif::ProgressBar;

#[test]
fn sweep_gives_one_subject_pulse_per_crash_key() {
    let grid = GridLevels::default();
    let settings = VehicleSettings::default();
    let bar = ProgressBar::hidden();
    let base = common::project_path("pipelines");
    let t = run_sweep(&settings, &grid, &base, &bar).unwrap();
    let n = grid.n_speeds as u64;
    assert_eq!(bar.length(), Some(5 * n), "5 simulations a speed");
    assert_eq!(bar.position(), 5 * n);
    let keys = grid.crash_keys();
    assert_eq!(t.subjects.len(), 6 * n as usize);
    assert!(t.subjects.iter().zip(&keys).all(|(s, k)| s.key == *k));
    assert_eq!(t.pulse_features.height(), 6 * n as usize);
    let names: Vec<String> = t
        .pulse_features
        .get_column_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    for c in [
        "mode",
        "vehicle",
        "partner",
        "speed_index",
        "impact_speed_kph",
        "closing_speed_kph",
        "mass_kg",
        "delta_v_kph",
        "crash_delta_v_kph",
        "peak_g",
        "t_peak_ms",
        "peak_disp_m",
        "t_peak_disp_ms",
        "peak_g_raw",
    ] {
        assert!(names.iter().any(|n| n == c), "pulse_features lacks {c}");
    }
    let n_samples: usize = t.subjects.iter().map(|s| s.t_s.len()).sum();
    assert_eq!(t.pulses.height(), n_samples);
    // Both sides of a car–LTV run come from the same simulation: equal and opposite impulse
    // means delta-V × mass agree (compartment delta-V differs a little from the CM's).
    for i in 0..grid.n_speeds {
        let find = |v, p| {
            t.subjects
                .iter()
                .find(|s| {
                    s.key.mode == Mode::HeadOn
                        && s.key.vehicle == v
                        && s.key.partner == p
                        && s.key.speed_index == i
                })
                .unwrap()
        };
        let c = find(VehicleClass::Car, Partner::Ltv);
        let l = find(VehicleClass::Ltv, Partner::Car);
        assert_eq!(c.impact_speed_kph, settings.headon_speeds_kph[i]);
        assert_eq!(c.closing_speed_kph, 2.0 * settings.headon_speeds_kph[i]);
        assert!(
            c.features.delta_v_kph > l.features.delta_v_kph,
            "the car is lighter"
        );
        assert!(c.mass_kg < l.mass_kg);
    }
    // Severity grows with speed in every configuration.
    for w in t.subjects.windows(2) {
        if w[0].key.mode == w[1].key.mode
            && w[0].key.vehicle == w[1].key.vehicle
            && w[0].key.partner == w[1].key.partner
        {
            assert!(w[1].features.delta_v_kph > w[0].features.delta_v_kph);
        }
    }
}

#[test]
fn speed_list_length_must_match_the_grid() {
    let grid = GridLevels::default();
    let settings = VehicleSettings {
        barrier_speeds_kph: vec![56.0],
        ..Default::default()
    };
    let e = run_sweep(
        &settings,
        &grid,
        std::path::Path::new("."),
        &ProgressBar::hidden(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains("barrier_speeds_kph") && e.contains(&format!("n_speeds = {}", grid.n_speeds)),
        "{e}"
    );
}
