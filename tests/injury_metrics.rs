//! HIC against the O(n·m) reference and closed forms, the 3 ms clips, and the probability
//! vectors of every risk-curve set for any metric value ≥ 0.

use crate::common::closed_form::{constant_pulse_hic, HalfSine};

use fsm::injury::DataTable;
use fsm::injury::{
    clip_continuous, clip_cumulative, hic, hic_reference, hic_short_long, risk::Metric,
    RiskCurveFile, Signal, HIC15_WINDOW_S, HIC36_WINDOW_S,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// A random non-negative signal, evenly or unevenly sampled, with a few bumps and noise.
fn random_signal(rng: &mut ChaCha8Rng, uneven: bool) -> (Vec<f64>, Vec<f64>) {
    let n = rng.random_range(50..1500);
    let mut t = Vec::with_capacity(n);
    let mut x = 0.0;
    for _ in 0..n {
        t.push(x);
        x += if uneven {
            rng.random_range(2e-5..4e-4)
        } else {
            1e-4
        };
    }
    let bumps: Vec<(f64, f64, f64)> = (0..rng.random_range(1..5))
        .map(|_| {
            (
                rng.random_range(0.0..x),
                rng.random_range(0.002..0.03),
                rng.random_range(5.0..120.0),
            )
        })
        .collect();
    let a = t
        .iter()
        .map(|&ti| {
            let s: f64 = bumps
                .iter()
                .map(|&(c, w, h)| h * (-((ti - c) / w).powi(2)).exp())
                .sum();
            (s + rng.random_range(0.0..8.0)).max(0.0)
        })
        .collect();
    (t, a)
}

#[test]
fn fast_hic_equals_the_reference_scan_on_random_signals() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for k in 0..300 {
        let (t, a) = random_signal(&mut rng, k % 2 == 1);
        let s = Signal::resultant(&t, &a).unwrap();
        for w in [HIC15_WINDOW_S, HIC36_WINDOW_S] {
            let fast = hic(&s, w).unwrap();
            let slow = hic_reference(&s, w).unwrap();
            // the same window's value, so the same bits: the search is exact, not close
            assert_eq!(
                fast.value, slow.value,
                "signal {k}, W {w}: {fast:?} vs {slow:?}"
            );
            assert!(fast.t2_s - fast.t1_s <= w * (1.0 + 1e-9) && fast.t2_s > fast.t1_s);
            // the reported window gives the reported value
            let again = fsm::injury::hic::hic_of_window(&s, fast.t1_s, fast.t2_s).unwrap();
            assert!(rel(again, fast.value) <= 1e-12);
        }
    }
}

#[test]
fn fast_hic_is_exact_at_extreme_scales() {
    // The search screens windows by products (ΔV⁵ against best²·Δt³) only where they stay
    // normal numbers; signals scaled far beyond a crash's, and sampled far finer or coarser,
    // take the plain comparison and must still give the reference's value.
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for k in 0..60 {
        let (t, a) = random_signal(&mut rng, k % 2 == 1);
        let a_scale = [1e-70, 1e-20, 1e25, 1e80][k % 4];
        let t_scale = [1.0, 1e-28, 1e9][k % 3];
        let t: Vec<f64> = t.iter().map(|x| x * t_scale).collect();
        let a: Vec<f64> = a.iter().map(|x| x * a_scale).collect();
        let s = Signal::resultant(&t, &a).unwrap();
        for w in [HIC15_WINDOW_S * t_scale, HIC36_WINDOW_S * t_scale] {
            let fast = hic(&s, w).unwrap();
            let slow = hic_reference(&s, w).unwrap();
            assert_eq!(
                fast.value, slow.value,
                "signal {k}, W {w}: {fast:?} vs {slow:?}"
            );
        }
    }
}

#[test]
fn hic15_and_hic36_together_equal_each_alone() {
    // The joint search seeds HIC36 with HIC15's window; the values must be those of the
    // separate searches to the bit, and each window must give its value.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for k in 0..300 {
        let (t, a) = random_signal(&mut rng, k % 3 == 1);
        let s = Signal::resultant(&t, &a).unwrap();
        let (h15, h36) = hic_short_long(&s, HIC15_WINDOW_S, HIC36_WINDOW_S).unwrap();
        for (h, w) in [(h15, HIC15_WINDOW_S), (h36, HIC36_WINDOW_S)] {
            let alone = hic(&s, w).unwrap();
            assert_eq!(h.value, alone.value, "signal {k}, W {w}");
            assert!(h.t2_s - h.t1_s <= w * (1.0 + 1e-9) && h.t2_s > h.t1_s);
            let again = fsm::injury::hic::hic_of_window(&s, h.t1_s, h.t2_s).unwrap();
            assert!(rel(again, h.value) <= 1e-12);
        }
    }
    let s = Signal::resultant(&[0.0, 0.01, 0.02], &[1.0, 2.0, 1.0]).unwrap();
    assert!(hic_short_long(&s, HIC36_WINDOW_S, HIC15_WINDOW_S).is_err());
}

/// Time a linearly interpolated signal spends above `l`, written out afresh for the check.
fn time_above_by_segments(t: &[f64], a: &[f64], l: f64) -> f64 {
    let mut total = 0.0;
    for k in 0..t.len() - 1 {
        let (a0, a1, dt) = (a[k], a[k + 1], t[k + 1] - t[k]);
        total += if a0 > l && a1 > l {
            dt
        } else if a0 > l {
            dt * (a0 - l) / (a0 - a1)
        } else if a1 > l {
            dt * (a1 - l) / (a1 - a0)
        } else {
            0.0
        };
    }
    total
}

#[test]
fn cumulative_clip_is_where_the_time_above_falls_to_the_window() {
    // Against a plain bisection of the time above the level, to the bisection's resolution.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for k in 0..300 {
        let (t, a) = random_signal(&mut rng, k % 2 == 1);
        let s = Signal::resultant(&t, &a).unwrap();
        if s.duration() < 0.003 {
            continue;
        }
        let got = clip_cumulative(&s, 0.003).unwrap();
        let (mut lo, mut hi) = (0.0f64, s.peak());
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if time_above_by_segments(&t, &a, mid) <= 0.003 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let floor = a.iter().copied().fold(f64::INFINITY, f64::min);
        let want = hi.max(floor);
        assert!(
            (got - want).abs() <= 1e-9 * want.max(1.0),
            "signal {k}: {got} vs {want}"
        );
    }
}

#[test]
fn half_sine_hic_matches_the_closed_form() {
    for (amp, dur) in [(80.0f64, 0.010f64), (60.0, 0.030), (45.0, 0.100)] {
        let pulse = HalfSine {
            amp_g: amp,
            dur_s: dur,
        };
        let dt: f64 = 2e-6;
        let n = (dur / dt).round() as usize;
        let t: Vec<f64> = (0..=n).map(|k| k as f64 * dt).collect();
        let a: Vec<f64> = t.iter().map(|&x| pulse.accel_g(x).max(0.0)).collect();
        let s = Signal::resultant(&t, &a).unwrap();
        for w in [HIC15_WINDOW_S, HIC36_WINDOW_S] {
            let got = hic(&s, w).unwrap().value;
            let want = pulse.hic(w);
            // trapezoid and window quantisation errors are O(dt/T)
            assert!(
                rel(got, want) < 2e-4,
                "A {amp} T {dur} W {w}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn uneven_sampling_of_a_constant_pulse_keeps_the_closed_form() {
    // Sample times on a 0.5 ms lattice with random gaps: the constant 60 g HIC36 is exact when
    // some pair of samples spans exactly 36 ms.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut t = vec![0.0];
    let mut k = 0u32;
    while k < 100 {
        k += rng.random_range(1..4);
        t.push(k as f64 * 5e-4);
    }
    let a = vec![60.0; t.len()];
    let s = Signal::resultant(&t, &a).unwrap();
    let has_36 = t
        .iter()
        .any(|&x| t.iter().any(|&y| (y - x - 0.036).abs() < 1e-12));
    let got = hic(&s, HIC36_WINDOW_S).unwrap().value;
    assert!(has_36, "the seeded lattice has a 36 ms pair");
    let want = constant_pulse_hic(60.0, HIC36_WINDOW_S);
    assert!(rel(got, want) < 1e-9, "{got}");
    assert!(got <= want * (1.0 + 1e-9));
}

#[test]
fn continuous_clip_never_exceeds_the_cumulative_clip() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for k in 0..100 {
        let (t, a) = random_signal(&mut rng, k % 2 == 0);
        let s = Signal::resultant(&t, &a).unwrap();
        if s.duration() < 0.003 {
            continue;
        }
        let cont = clip_continuous(&s, 0.003).unwrap();
        let cum = clip_cumulative(&s, 0.003).unwrap();
        assert!(cont <= cum + 1e-9, "signal {k}: {cont} > {cum}");
        assert!(cum <= s.peak() + 1e-12);
    }
}

#[test]
fn bad_signals_are_rejected() {
    use fsm::injury::SignalError as E;
    assert!(matches!(
        Signal::resultant(&[0.0], &[1.0]),
        Err(E::TooShort(1))
    ));
    assert!(matches!(
        Signal::resultant(&[0.0, 0.0], &[1.0, 1.0]),
        Err(E::NonIncreasingTime { index: 1, .. })
    ));
    assert!(matches!(
        Signal::resultant(&[0.0, 1.0], &[1.0, f64::NAN]),
        Err(E::NotFinite { index: 1, .. })
    ));
    assert!(matches!(
        Signal::resultant(&[0.0, 1.0], &[1.0, -1.0]),
        Err(E::Negative { index: 1, .. })
    ));
    assert!(matches!(
        Signal::resultant(&[0.0, 1.0], &[1.0]),
        Err(E::LengthMismatch { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn every_probability_vector_is_non_negative_and_sums_to_one(
        hic_value in prop_oneof![0.0f64..5000.0, 0.0f64..1e7, Just(0.0)],
        cti_value in prop_oneof![0.0f64..4.0, 0.0f64..1e4, Just(0.0)],
        femur_value in prop_oneof![0.0f64..30.0, 0.0f64..1e4, Just(0.0)],
        deflection_mm in prop_oneof![0.0f64..120.0, 0.0f64..1e4, Just(0.0)],
        age in prop_oneof![16.0f64..99.0, Just(0.0)],
    ) {
        let f = RiskCurveFile::embedded();
        for set in &f.set {
            let x = match set.metric {
                Metric::Hic => hic_value,
                Metric::Cti => cti_value,
                Metric::Femur => femur_value,
                Metric::ChestDeflection => deflection_mm,
            };
            // Curves with an age term are checked across ages too; the others ignore it.
            let v = set.ais_vector_at(x, Some(age)).unwrap();
            prop_assert!(v.iter().all(|p| *p >= 0.0), "{} at {x}: {v:?}", set.name);
            let sum: f64 = v.iter().sum();
            prop_assert!((sum - 1.0).abs() < 1e-12, "{} at {x}: sum {sum}", set.name);
        }
    }
}
