//! Head Injury Criterion (49 CFR 571.208 S6.2):
//! HIC = max over t1 < t2, t2 − t1 ≤ W, of (t2 − t1)·[∫ a dt / (t2 − t1)]^2.5,
//! with a the resultant head acceleration in g and t in seconds (W = 15 ms or 36 ms).
//!
//! As in the usual digital practice, t1 and t2 range over the sample times and the integral is
//! trapezoidal. [`hic`] finds the exact maximum of that discrete problem without scanning every
//! pair. With V the running integral (non-decreasing, as a ≥ 0), HIC(i, j) = ΔV·(ΔV/Δt)^1.5.
//! Samples are grouped in blocks; for starts in block I and ends in block J, ΔV is at most
//! V(end of J) − V(start of I), and the mean ΔV/Δt is at most both the largest sample from I to
//! J and that ΔV over the smallest gap between the blocks. Block pairs are scanned in decreasing
//! order of that bound until it falls to the best value found, so only the block pairs near the
//! peak are scanned sample by sample; the windows starting at the largest sample give the first
//! best value, and [`hic_short_long`] starts the long window's search from the short one's.
//! A start block's bound grows with its end block, so one test over its whole range passes
//! over most start blocks, and a window is compared with the best as ΔV⁵ against best²·Δt³
//! (products only), its root and division taken only for a window that may beat it.
//! [`hic_reference`] is the plain O(n·m) scan it is checked against.

use super::signal::{check_window, Signal, SignalError};
use serde::Serialize;

/// A HIC value and the window that gives it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Hic {
    pub value: f64,
    pub t1_s: f64,
    pub t2_s: f64,
}

/// Relative slack on the window length, so that a 15 ms window of samples spaced 0.1 ms is not
/// lost to the rounding of the sample times.
const WINDOW_SLACK: f64 = 1e-9;

#[inline]
fn within(dt: f64, w: f64) -> bool {
    dt <= w * (1.0 + WINDOW_SLACK)
}

#[inline]
fn hic_of(dv: f64, dt: f64) -> f64 {
    if dv <= 0.0 {
        0.0
    } else {
        // m²·√m is powf(2.5) without the general power routine, which dominated profiles
        let m = dv / dt;
        dt * m * m * m.sqrt()
    }
}

/// Every window starting at sample `i` and ending in `j0..=j_last` within the window,
/// `best` updated in place. A window beats the best value b exactly when ΔV²·⁵/Δt¹·⁵ > b, that
/// is ΔV⁵ > b²·Δt³: that test needs products only, so it screens each window and the value
/// itself (a division and a root) is computed only for those it passes. It is widened by
/// [`BOUND_SLACK`], far more than the rounding of either side, so it never turns a better
/// window away; the stored values are those of [`hic_of`], as in the plain scan.
#[inline]
fn scan_row(
    t: &[f64],
    v: &[f64],
    i: usize,
    j0: usize,
    j_last: usize,
    window_s: f64,
    best: &mut (f64, usize, usize),
) {
    if !within(t[j0] - t[i], window_s) {
        return;
    }
    let mut j_end = j0;
    while j_end < j_last && within(t[j_end + 1] - t[i], window_s) {
        j_end += 1;
    }
    // with no best yet (a search's first row), the row's first window gives one, so that the
    // rest of the row can be screened by products
    if best.0 < PRODUCTS_MIN_BEST {
        let h = hic_of(v[j0] - v[i], t[j0] - t[i]);
        if h > best.0 {
            *best = (h, i, j0);
        }
    }
    if products_in_range(best.0, v[j_end] - v[i], t[j0] - t[i], window_s) {
        let mut b2 = best.0 * best.0;
        for j in j0..=j_end {
            let (dv, dt) = (v[j] - v[i], t[j] - t[i]);
            let dv2 = dv * dv;
            if dv2 * dv2 * dv * (1.0 + BOUND_SLACK) > b2 * (dt * dt * dt) {
                let h = hic_of(dv, dt);
                if h > best.0 {
                    *best = (h, i, j);
                    b2 = h * h;
                }
            }
        }
    } else {
        for j in j0..=j_end {
            let h = hic_of(v[j] - v[i], t[j] - t[i]);
            if h > best.0 {
                *best = (h, i, j);
            }
        }
    }
}

/// The smallest best value the product screen takes (see [`products_in_range`]).
const PRODUCTS_MIN_BEST: f64 = 1e-60;

/// Whether ΔV⁵ and b²·Δt³ stay normal finite numbers for every window of a row (ΔV at most
/// `dv_max`, Δt from `dt_min` to the window): b in [1e-60, 1e60], ΔV ≤ 1e30, Δt in [1e-30,
/// 1e10] keep both sides of every comparison that can pass within [1e-210, 1e150]. Crash
/// signals (b of 1 to 10⁴, ΔV below 10 g·s, Δt from 10⁻⁵ s) are far inside; others take the
/// plain comparison.
#[inline]
fn products_in_range(best: f64, dv_max: f64, dt_min: f64, window_s: f64) -> bool {
    (PRODUCTS_MIN_BEST..=1e60).contains(&best)
        && dv_max <= 1e30
        && dt_min >= 1e-30
        && window_s <= 1e10
}

fn result(t: &[f64], value: f64, i: usize, j: usize) -> Hic {
    Hic {
        value,
        t1_s: t[i],
        t2_s: t[j],
    }
}

/// The window must hold at least one pair of samples.
fn check_sampling(t: &[f64], window_s: f64) -> Result<(), SignalError> {
    let min_step = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    if within(min_step, window_s) {
        Ok(())
    } else {
        Err(SignalError::CoarserThanWindow {
            window_s,
            min_step_s: min_step,
        })
    }
}

/// Samples per block of the block-pair search.
const BLOCK: usize = 16;

/// HIC with window `window_s` (0.015 for HIC15, 0.036 for HIC36), exact over sample windows.
pub fn hic(signal: &Signal, window_s: f64) -> Result<Hic, SignalError> {
    check_window(window_s)?;
    check_sampling(signal.t(), window_s)?;
    let v = signal.cumulative_integral();
    let blocks = Blocks::new(signal.a());
    let best = search(signal.t(), &v, &blocks, window_s, (0.0, 0, 1));
    Ok(result(signal.t(), best.0, best.1, best.2))
}

/// HIC over a short and a long window at once (HIC15 and HIC36), exact as [`hic`] each.
/// Every window of the short search is a window of the long one, so the short answer starts
/// the long search as its best so far; the running integral and the block maxima are computed
/// once.
pub fn hic_short_long(
    signal: &Signal,
    short_s: f64,
    long_s: f64,
) -> Result<(Hic, Hic), SignalError> {
    check_window(short_s)?;
    check_window(long_s)?;
    if short_s > long_s {
        return Err(SignalError::WindowOrder { short_s, long_s });
    }
    check_sampling(signal.t(), short_s)?;
    let t = signal.t();
    let v = signal.cumulative_integral();
    let blocks = Blocks::new(signal.a());
    let short = search(t, &v, &blocks, short_s, (0.0, 0, 1));
    let long = search(t, &v, &blocks, long_s, short);
    Ok((
        result(t, short.0, short.1, short.2),
        result(t, long.0, long.1, long.2),
    ))
}

/// The samples' blocks: each block's largest sample a and a^1.5, and the largest sample.
struct Blocks {
    n: usize,
    max: Vec<f64>,
    /// a^1.5 of each block's largest sample: a pair's bound is at most ΔV times the largest
    /// of these over its blocks, a test with no root or division
    max_15: Vec<f64>,
    /// The last sample of the largest value.
    peak: usize,
}

impl Blocks {
    fn new(a: &[f64]) -> Blocks {
        let max: Vec<f64> = a
            .chunks(BLOCK)
            .map(|b| b.iter().copied().fold(0.0, f64::max))
            .collect();
        let max_15 = max.iter().map(|m| m * m.sqrt()).collect();
        let mut peak = 0;
        for (k, &x) in a.iter().enumerate() {
            if x >= a[peak] {
                peak = k;
            }
        }
        Blocks {
            n: a.len(),
            max,
            max_15,
            peak,
        }
    }

    fn first(&self, k: usize) -> usize {
        k * BLOCK
    }

    fn last(&self, k: usize) -> usize {
        ((k + 1) * BLOCK).min(self.n) - 1
    }
}

/// The block-pair search for the best window of at most `window_s`, from `seed` (the best
/// value and window known so far, (0, 0, 1) for none); returns (value, i, j).
fn search(
    t: &[f64],
    v: &[f64],
    blocks: &Blocks,
    window_s: f64,
    seed: (f64, usize, usize),
) -> (f64, usize, usize) {
    let n = t.len();
    let nb = blocks.max.len();
    let (first, last) = (|k| blocks.first(k), |k| blocks.last(k));

    // A window starting at the largest sample is a real window: its best value is a floor
    // that discards most block pairs before their bound is even computed.
    let mut best = seed;
    if blocks.peak + 1 < n {
        scan_row(
            t,
            v,
            blocks.peak,
            blocks.peak + 1,
            n - 1,
            window_s,
            &mut best,
        );
    }

    // Bound every pair of blocks (starts in I, ends in J ≥ I) that can hold a window. A start
    // block's bound grows with its end block (ΔV and the largest sample both do), so the
    // bound over its whole range (ΔV to its last end block `hi`, the largest a^1.5 from I to
    // `hi`) bounds all its pairs: a start block that cannot beat the floor is passed over in
    // one test, and the pairs that remain are those the pair-by-pair test would keep.
    // `range_max` holds, in order, the blocks of I..=hi that no later block of the range
    // reaches (a monotone queue: both ends of the range only move on).
    let mut pairs = Vec::new();
    let mut hi = 0usize;
    let mut range_max = std::collections::VecDeque::new();
    for bi in 0..nb {
        while hi + 1 < nb && within(t[first(hi + 1)] - t[last(bi)], window_s) {
            hi += 1;
        }
        hi = hi.max(bi);
        while range_max.front().is_some_and(|&b| b < bi) {
            range_max.pop_front();
        }
        let mut next = range_max.back().map_or(bi, |&b| b + 1).max(bi);
        while next <= hi {
            while range_max
                .back()
                .is_some_and(|&b| blocks.max_15[b] <= blocks.max_15[next])
            {
                range_max.pop_back();
            }
            range_max.push_back(next);
            next += 1;
        }
        let whole = range_max.front().map_or(0.0, |&b| blocks.max_15[b]);
        if (v[last(hi)] - v[first(bi)]) * whole * (1.0 + BOUND_SLACK) <= best.0 {
            continue;
        }
        let (mut a_max, mut a_max_15) = (0.0f64, 0.0f64);
        for bj in bi..=hi {
            let gap = t[first(bj)] - t[last(bi)];
            a_max = a_max.max(blocks.max[bj]);
            a_max_15 = a_max_15.max(blocks.max_15[bj]);
            let dv = v[last(bj)] - v[first(bi)];
            if dv * a_max_15 * (1.0 + BOUND_SLACK) <= best.0 {
                continue;
            }
            let mean = if gap > 0.0 {
                a_max.min(dv / gap)
            } else {
                a_max
            };
            // m·√m rather than powf(1.5); the bound is widened by far more than the rounding
            // of either, so it never falls below a pair's true best
            pairs.push((dv * mean * mean.sqrt() * (1.0 + BOUND_SLACK), bi, bj));
        }
    }
    // Scan the most promising pair first; its value then discards most pairs before the
    // sort, which only orders the survivors (the scan order, and so the answer, is that of
    // sorting them all).
    pairs.retain(|p| p.0 > best.0);
    let top = pairs
        .iter()
        .enumerate()
        .max_by(|x, y| x.1 .0.total_cmp(&y.1 .0))
        .map(|(k, _)| k);
    if let Some(k) = top {
        let (_, bi, bj) = pairs.swap_remove(k);
        scan_blocks(
            t,
            v,
            first(bi)..=last(bi),
            first(bj)..=last(bj),
            window_s,
            &mut best,
        );
    }
    pairs.retain(|p| p.0 > best.0);
    pairs.sort_unstable_by(|x, y| y.0.total_cmp(&x.0));
    for &(bound, bi, bj) in &pairs {
        if bound <= best.0 {
            break;
        }
        scan_blocks(
            t,
            v,
            first(bi)..=last(bi),
            first(bj)..=last(bj),
            window_s,
            &mut best,
        );
    }
    best
}

/// Relative widening of the block-pair bounds.
const BOUND_SLACK: f64 = 1e-9;

/// Every window starting in `starts` and ending in `ends`, `best` updated in place.
fn scan_blocks(
    t: &[f64],
    v: &[f64],
    starts: std::ops::RangeInclusive<usize>,
    ends: std::ops::RangeInclusive<usize>,
    window_s: f64,
    best: &mut (f64, usize, usize),
) {
    let (j_first, j_last) = (*ends.start(), *ends.end());
    for i in starts {
        let j0 = j_first.max(i + 1);
        if j0 > j_last {
            continue;
        }
        // every window of this row has ΔV ≤ V(j_last) − V(i) and Δt ≥ t(j0) − t(i)
        let dv_max = v[j_last] - v[i];
        if hic_of(dv_max, t[j0] - t[i]) * (1.0 + BOUND_SLACK) <= best.0 {
            continue;
        }
        scan_row(t, v, i, j0, j_last, window_s, best);
    }
}

/// The plain scan over every pair of samples within the window (the reference).
pub fn hic_reference(signal: &Signal, window_s: f64) -> Result<Hic, SignalError> {
    check_window(window_s)?;
    check_sampling(signal.t(), window_s)?;
    let t = signal.t();
    let v = signal.cumulative_integral();
    let mut best = (0.0, 0usize, 1usize);
    for i in 0..t.len() - 1 {
        for j in i + 1..t.len() {
            let dt = t[j] - t[i];
            if !within(dt, window_s) {
                break;
            }
            let h = hic_of(v[j] - v[i], dt);
            if h > best.0 {
                best = (h, i, j);
            }
        }
    }
    Ok(result(t, best.0, best.1, best.2))
}

/// HIC of a window [t1, t2] given by sample times (for checking a reported window).
pub fn hic_of_window(signal: &Signal, t1_s: f64, t2_s: f64) -> Option<f64> {
    let t = signal.t();
    let i = t.iter().position(|&x| x == t1_s)?;
    let j = t.iter().position(|&x| x == t2_s)?;
    if j <= i {
        return None;
    }
    let v = signal.cumulative_integral();
    Some(hic_of(v[j] - v[i], t[j] - t[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sampled(f: impl Fn(f64) -> f64, t_end: f64, dt: f64) -> (Vec<f64>, Vec<f64>) {
        let n = (t_end / dt).round() as usize;
        let t: Vec<f64> = (0..=n).map(|k| k as f64 * dt).collect();
        let a = t.iter().map(|&x| f(x)).collect();
        (t, a)
    }

    #[test]
    fn constant_pulse_matches_the_closed_form() {
        // 60 g for 50 ms: A^2.5·min(T, W) → HIC36 ≈ 1003.9, HIC15 ≈ 418.3 (injury-risk.md).
        let (t, a) = sampled(|_| 60.0, 0.050, 1e-4);
        let s = Signal::resultant(&t, &a).unwrap();
        let h36 = hic(&s, 0.036).unwrap();
        let h15 = hic(&s, 0.015).unwrap();
        let exact36 = 60f64.powf(2.5) * 0.036;
        let exact15 = 60f64.powf(2.5) * 0.015;
        assert!((h36.value - exact36).abs() / exact36 < 1e-9, "{h36:?}");
        assert!((h15.value - exact15).abs() / exact15 < 1e-9, "{h15:?}");
        assert!((h36.value - 1003.9).abs() < 0.05 && (h15.value - 418.3).abs() < 0.05);
        assert!((h36.t2_s - h36.t1_s - 0.036).abs() < 1e-9);
        // shorter than the window: A^2.5·T
        let (t, a) = sampled(|_| 60.0, 0.010, 1e-4);
        let s = Signal::resultant(&t, &a).unwrap();
        let exact = 60f64.powf(2.5) * 0.010;
        assert!((hic(&s, 0.015).unwrap().value - exact).abs() / exact < 1e-9);
    }

    #[test]
    fn empty_window_bound_and_bad_window() {
        let s = Signal::resultant(&[0.0, 0.01], &[0.0, 0.0]).unwrap();
        assert_eq!(hic(&s, 0.036).unwrap().value, 0.0);
        assert!(matches!(
            hic(&s, 0.005),
            Err(SignalError::CoarserThanWindow { .. })
        ));
        assert!(matches!(hic(&s, 0.0), Err(SignalError::BadWindow(_))));
        assert!(matches!(hic(&s, f64::NAN), Err(SignalError::BadWindow(_))));
    }
}
