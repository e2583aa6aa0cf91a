//! Chest acceleration 3 ms clips (49 CFR 571.208 S6.3: 60 g "except intervals whose cumulative
//! duration is not more than 3 ms"). Two readings are in use and they differ:
//!
//! - **cumulative** (the regulation's wording): the lowest level L such that the total time the
//!   signal spends above L is at most the window;
//! - **continuous** (the common continuous-window clip): the highest level L that the signal
//!   stays at or above for one unbroken interval of the window's length.
//!
//! The continuous clip never exceeds the cumulative one. Both treat the signal as linear between
//! samples, so crossing times are interpolated and the result does not depend on where samples
//! fall. The time above L is monotone and piecewise linear in L (breaks at the sample values),
//! so the cumulative clip is solved on its bracket of neighbouring sample values; the longest
//! run above L is monotone too, and the continuous clip is found by bisection on L to rounding
//! precision.

use super::signal::{check_window, Signal, SignalError};
use serde::{Deserialize, Serialize};

/// Which 3 ms clip a chest acceleration value is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClipKind {
    /// The regulation's reading: total time above the level ≤ the window.
    #[default]
    Cumulative,
    /// One unbroken interval of the window's length at or above the level.
    Continuous,
}

impl ClipKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ClipKind::Cumulative => "cumulative",
            ClipKind::Continuous => "continuous",
        }
    }
}

/// The regulation's clip window, 3 ms.
pub const CLIP_WINDOW_S: f64 = 0.003;

/// The clip of one kind.
pub fn clip(signal: &Signal, window_s: f64, kind: ClipKind) -> Result<f64, SignalError> {
    match kind {
        ClipKind::Cumulative => clip_cumulative(signal, window_s),
        ClipKind::Continuous => clip_continuous(signal, window_s),
    }
}

/// Lowest level whose total exceedance time is at most `window_s`.
pub fn clip_cumulative(signal: &Signal, window_s: f64) -> Result<f64, SignalError> {
    check_clip(signal, window_s)?;
    // time_above(L) is non-increasing, and on the open interval between two neighbouring
    // sample values it is linear in L (each segment's share above L is a fixed linear
    // expression there). At a sample value it can drop: segments flat at exactly that level
    // count fully just below it and not at all at it. So find the two neighbouring sample
    // values lo < hi where it falls to the window, then solve the line from lo to hi's left
    // limit, or answer hi when even that limit exceeds the window. The search halves the
    // candidate values by selection (no sort), and drops the segments that lie wholly at or
    // below lo: they add exactly 0 at every level above it.
    let (t, a) = (signal.t(), signal.a());
    let mut segments: Vec<usize> = (0..t.len() - 1).collect();
    let above = |segments: &[usize], l: f64| -> f64 {
        segments.iter().map(|&k| segment_above(t, a, k, l).0).sum()
    };
    let mut lo = a.iter().copied().fold(f64::INFINITY, f64::min);
    if above(&segments, lo) <= window_s {
        return Ok(lo);
    }
    // Invariant: lo is a sample value with time above > window, hi one with ≤ window (nothing
    // lies above the peak), and `candidates` are the sample values strictly between them.
    let mut hi = signal.peak();
    let mut candidates: Vec<f64> = a.iter().copied().filter(|&x| x > lo && x < hi).collect();
    // The first split is not at the median but near the top: the level lies where a few
    // window-lengths of signal are above it, so a value ranked a few windows' worth of samples
    // from the top usually falls below it, and every segment and candidate under that value
    // goes at once. The answer does not depend on the splits (the bracketing pair of sample
    // values is unique, and the dropped segments add exact zeros).
    let per_window = window_s * (t.len() - 1) as f64 / signal.duration();
    let top = (4.0 * per_window).ceil().max(64.0) as usize;
    let mut first_split = candidates.len() > 2 * top;
    while !candidates.is_empty() {
        let m = if std::mem::take(&mut first_split) {
            candidates.len() - top
        } else {
            candidates.len() / 2
        };
        let (_, &mut x, _) = candidates.select_nth_unstable_by(m, f64::total_cmp);
        if above(&segments, x) <= window_s {
            hi = x;
            candidates.retain(|&c| c < x);
        } else {
            lo = x;
            candidates.retain(|&c| c > x);
            segments.retain(|&k| a[k].max(a[k + 1]) > lo);
        }
    }
    let t0 = above(&segments, lo);
    // the left limit at hi: the same expressions, a sample at hi counted as above
    let t1: f64 = segments
        .iter()
        .map(|&k| segment_at_least(t, a, k, hi))
        .sum();
    if t1 > window_s {
        return Ok(hi);
    }
    // t0 > window ≥ t1, so the line crosses the window inside [lo, hi]
    let l = lo + (t0 - window_s) / (t0 - t1) * (hi - lo);
    Ok(l.clamp(lo, hi))
}

/// Time of segment k at or above `l`: the left limit of [`segment_above`] at `l`.
fn segment_at_least(t: &[f64], a: &[f64], k: usize, l: f64) -> f64 {
    let (a0, a1) = (a[k], a[k + 1]);
    let dt = t[k + 1] - t[k];
    match (a0 >= l, a1 >= l) {
        (true, true) => dt,
        (false, false) => 0.0,
        (true, false) => dt * (a0 - l) / (a0 - a1),
        (false, true) => dt * (a1 - l) / (a1 - a0),
    }
}

/// Highest level held for one unbroken interval of `window_s`.
pub fn clip_continuous(signal: &Signal, window_s: f64) -> Result<f64, SignalError> {
    check_clip(signal, window_s)?;
    // longest_run(L) is non-increasing in L; a run of exactly the window still counts.
    let hold = |l: f64| longest_run(signal, l) >= window_s * (1.0 - 1e-12);
    Ok(bisect(signal, |l| !hold(l)))
}

fn check_clip(signal: &Signal, window_s: f64) -> Result<(), SignalError> {
    check_window(window_s)?;
    if signal.duration() < window_s {
        return Err(SignalError::ShorterThanWindow {
            duration_s: signal.duration(),
            window_s,
        });
    }
    Ok(())
}

/// Smallest L in [min a, max a] with `done(L)` true, `done` monotone (false then true).
fn bisect(signal: &Signal, done: impl Fn(f64) -> bool) -> f64 {
    let a = signal.a();
    let mut lo = a.iter().copied().fold(f64::INFINITY, f64::min);
    let mut hi = signal.peak();
    if done(lo) {
        return lo;
    }
    // Invariant: done(hi) (nothing exceeds the peak), !done(lo).
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if done(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// Time of segment k (from sample k to k+1) spent strictly above `l`, linear between samples.
fn segment_above(t: &[f64], a: &[f64], k: usize, l: f64) -> (f64, bool, bool) {
    let (a0, a1) = (a[k], a[k + 1]);
    let dt = t[k + 1] - t[k];
    let (above0, above1) = (a0 > l, a1 > l);
    let time = match (above0, above1) {
        (true, true) => dt,
        (false, false) => 0.0,
        (true, false) => dt * (a0 - l) / (a0 - a1),
        (false, true) => dt * (a1 - l) / (a1 - a0),
    };
    (time, above0, above1)
}

/// Longest unbroken time at or above `l` (run lengths join across samples above `l`).
fn longest_run(signal: &Signal, l: f64) -> f64 {
    let (t, a) = (signal.t(), signal.a());
    let mut best = 0.0f64;
    let mut run = 0.0f64;
    for k in 0..t.len() - 1 {
        let (a0, a1) = (a[k], a[k + 1]);
        let dt = t[k + 1] - t[k];
        let (in0, in1) = (a0 >= l, a1 >= l);
        match (in0, in1) {
            (true, true) => run += dt,
            (true, false) => {
                run += dt * (a0 - l) / (a0 - a1);
                best = best.max(run);
                run = 0.0;
            }
            (false, true) => run = dt * (a1 - l) / (a1 - a0),
            (false, false) => run = 0.0,
        }
        best = best.max(run);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_sine_clip_is_the_closed_form_for_both_readings() {
        // A sin(πt/T): the level held for τ around the peak is A cos(πτ/(2T)).
        let (amp, dur, dt) = (50.0, 0.060f64, 1e-5f64);
        let n = (dur / dt).round() as usize;
        let t: Vec<f64> = (0..=n).map(|k| k as f64 * dt).collect();
        let a: Vec<f64> = t
            .iter()
            .map(|&x| (amp * (std::f64::consts::PI * x / dur).sin()).max(0.0))
            .collect();
        let s = Signal::resultant(&t, &a).unwrap();
        let exact = amp * (std::f64::consts::PI * 0.003 / (2.0 * dur)).cos();
        for kind in [ClipKind::Cumulative, ClipKind::Continuous] {
            let c = clip(&s, CLIP_WINDOW_S, kind).unwrap();
            assert!((c - exact).abs() < 1e-5, "{kind:?}: {c} vs {exact}");
        }
    }

    #[test]
    fn two_short_spikes_separate_the_readings() {
        // 30 g base with two 2 ms plateaus at 40 g: 4 ms above 30 g in total but never 3 ms in
        // one piece, so the regulation's cumulative clip is 40 g and the continuous one 30 g.
        let mut t = vec![0.0];
        let mut a = vec![30.0];
        let mut push = |tt: f64, aa: f64| {
            t.push(tt);
            a.push(aa);
        };
        push(0.010, 30.0);
        push(0.0101, 40.0);
        push(0.0121, 40.0);
        push(0.0122, 30.0);
        push(0.020, 30.0);
        push(0.0201, 40.0);
        push(0.0221, 40.0);
        push(0.0222, 30.0);
        push(0.040, 30.0);
        let s = Signal::resultant(&t, &a).unwrap();
        let cum = clip_cumulative(&s, 0.003).unwrap();
        let cont = clip_continuous(&s, 0.003).unwrap();
        assert!((cum - 40.0).abs() < 1e-9, "{cum}");
        assert!((cont - 30.0).abs() < 1e-9, "{cont}");
    }

    #[test]
    fn too_short_a_signal_is_an_error() {
        let s = Signal::resultant(&[0.0, 0.001], &[1.0, 2.0]).unwrap();
        assert!(matches!(
            clip_cumulative(&s, 0.003),
            Err(SignalError::ShorterThanWindow { .. })
        ));
    }
}
