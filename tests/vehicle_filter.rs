//! SAE J211/1 CFC filter against its defined response, and the pulse features.
use crate::common::closed_form::HalfSine;

use fsm::vehicle::filter::J211;
use fsm::vehicle::{cfc_filter, pulse_features, pulse_features_with_speed};

/// Amplitude ratio and phase (rad) of the filter for a sine at `f_hz`, from a least-squares fit
/// of sine and cosine over the middle half of a long record (away from the ends).
fn measured_response(f_hz: f64, dt: f64, cfc: f64) -> (f64, f64) {
    let n = (2.0 / dt) as usize;
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let x: Vec<f64> = (0..n).map(|i| (w * i as f64 * dt).sin()).collect();
    let y = cfc_filter(&x, dt, cfc);
    let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, yi) in y.iter().enumerate().take(3 * n / 4).skip(n / 4) {
        let (s, c) = (w * i as f64 * dt).sin_cos();
        ss += s * s;
        sc += s * c;
        cc += c * c;
        ys += yi * s;
        yc += yi * c;
    }
    let det = ss * cc - sc * sc;
    let a = (ys * cc - yc * sc) / det;
    let b = (yc * ss - ys * sc) / det;
    ((a * a + b * b).sqrt(), b.atan2(a))
}

fn db(r: f64) -> f64 {
    20.0 * r.log10()
}

#[test]
fn cfc60_matches_its_closed_form_response_with_zero_phase() {
    let j = J211::embedded();
    for dt in [1e-4, 5e-5, 1e-5] {
        for f in [2.0, 10.0, 30.0, 60.0, 80.0, 100.0, 150.0, 300.0] {
            if f * dt > 0.2 {
                continue;
            }
            let (gain, phase) = measured_response(f, dt, 60.0);
            let exact = j.response(f, dt, 60.0);
            assert!(
                (gain - exact).abs() < 1e-4,
                "dt {dt} f {f}: gain {gain} vs {exact}"
            );
            assert!(phase.abs() < 1e-4, "dt {dt} f {f}: phase {phase} rad");
        }
    }
}

#[test]
fn cfc60_lies_in_the_j211_corridor() {
    let j = J211::embedded();
    let dt = 1e-4;
    // Pass band up to f_H = CFC.
    for f in [0.5, 5.0, 20.0, 40.0, 60.0] {
        let g = db(measured_response(f, dt, 60.0).0);
        assert!(
            g <= j.passband_upper_db && g >= j.passband_lower_db,
            "{f} Hz: {g} dB"
        );
    }
    // At f_N = 1.667·CFC = 100 Hz: within the corridor, and the 4-pole Butterworth's −3 dB.
    let f_n = j.fn_factor * 60.0;
    let g = db(measured_response(f_n, dt, 60.0).0);
    assert!(g <= j.fn_upper_db && g >= j.fn_lower_db, "f_N: {g} dB");
    assert!((g + 3.0).abs() < 0.1, "f_N: {g} dB");
    // Well above f_N it attenuates steeply (4 poles: ~24 dB/octave).
    let g400 = db(measured_response(400.0, dt, 60.0).0);
    assert!(g400 < -30.0, "400 Hz: {g400} dB");
}

#[test]
fn higher_class_passes_more() {
    let dt = 1e-4;
    let x: Vec<f64> = (0..4000)
        .map(|i| (2.0 * std::f64::consts::PI * 150.0 * i as f64 * dt).sin())
        .collect();
    let rms = |v: &[f64]| (v[1000..3000].iter().map(|a| a * a).sum::<f64>() / 2000.0).sqrt();
    assert!(rms(&cfc_filter(&x, dt, 180.0)) > 3.0 * rms(&cfc_filter(&x, dt, 60.0)));
}

#[test]
fn features_of_a_half_sine_pulse_match_closed_form() {
    let pulse = HalfSine {
        amp_g: 30.0,
        dur_s: 0.1,
    };
    let (a, dt) = (pulse.amp_g, 1e-4);
    let t: Vec<f64> = (0..2001).map(|i| i as f64 * dt).collect();
    let acc: Vec<f64> = t.iter().map(|&s| pulse.accel_g(s)).collect();
    let f = pulse_features(&t, &acc).unwrap();
    let dv = pulse.delta_v_mps();
    assert!((f.delta_v_kph / 3.6 - dv).abs() < 1e-3 * dv, "{f:?}");
    assert!((f.peak_g - a).abs() < 0.005 * a, "{f:?}");
    assert!((f.t_peak_ms - pulse.t_peak_s() * 1e3).abs() <= 0.5, "{f:?}");
    assert_eq!(f.peak_g_raw, a);
    let x = pulse.travel_to_rest_m();
    assert!((f.peak_disp_m - x).abs() < 2e-3 * x, "{f:?} vs {x}");
    assert!((f.t_peak_disp_ms - pulse.dur_s * 1e3).abs() <= 2.0, "{f:?}");
    // Given the initial speed explicitly the same pulse gives the same numbers.
    let g = pulse_features_with_speed(&t, &acc, dv).unwrap();
    assert!(
        (g.peak_disp_m - f.peak_disp_m).abs() < 1e-3 * f.peak_disp_m,
        "{g:?}"
    );
    // A faster initial speed than the delta-V: the compartment is still moving at the end.
    let h = pulse_features_with_speed(&t, &acc, 2.0 * dv).unwrap();
    assert!(h.peak_disp_m > 2.0 * f.peak_disp_m);
}

#[test]
fn bad_pulses_are_refused_with_reasons() {
    let e = pulse_features(&[0.0, 1e-4], &[0.0, 1.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("at least 3"), "{e}");
    let e = pulse_features(&[0.0, 1e-4, 3e-4, 4e-4], &[0.0; 4])
        .unwrap_err()
        .to_string();
    assert!(e.contains("uniform"), "{e}");
    let e = pulse_features(&[0.0, 1e-4, 2e-4], &[0.0, f64::NAN, 0.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample 2"), "{e}");
    let e = pulse_features(&[0.0, 1e-4, 2e-4], &[0.0, 1.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 times but 2"), "{e}");
}
