//! A sampled acceleration signal checked once at the boundary: strictly increasing finite
//! times, finite values, at least two samples. Samples may be unevenly spaced; between samples
//! the signal is linear (trapezoidal integration, linear crossings), which every metric uses.

/// Why a signal cannot be evaluated. Indices are 0-based sample numbers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignalError {
    #[error("a signal needs at least two samples, got {0}")]
    TooShort(usize),
    #[error("time has {time} samples but acceleration has {accel}")]
    LengthMismatch { time: usize, accel: usize },
    #[error("sample {index}: {column} is not a finite number ({value})")]
    NotFinite {
        index: usize,
        column: &'static str,
        value: f64,
    },
    #[error("sample {index}: time {t_s} s does not increase (previous {previous_s} s)")]
    NonIncreasingTime {
        index: usize,
        t_s: f64,
        previous_s: f64,
    },
    #[error("sample {index}: resultant acceleration {value} g is negative")]
    Negative { index: usize, value: f64 },
    #[error("no two samples lie within the {window_s} s window (smallest spacing {min_step_s} s)")]
    CoarserThanWindow { window_s: f64, min_step_s: f64 },
    #[error("window {0} s must be a positive finite duration")]
    BadWindow(f64),
    #[error("the short window {short_s} s is longer than the long window {long_s} s")]
    WindowOrder { short_s: f64, long_s: f64 },
    #[error("the signal lasts {duration_s} s, shorter than the {window_s} s clip window")]
    ShorterThanWindow { duration_s: f64, window_s: f64 },
}

/// A validated resultant acceleration signal (time in s, acceleration in g, all ≥ 0).
#[derive(Debug, Clone, Copy)]
pub struct Signal<'a> {
    t: &'a [f64],
    a: &'a [f64],
}

impl<'a> Signal<'a> {
    /// Check a resultant signal: resultants are non-negative by construction, so a negative
    /// value means the caller passed a component, not a resultant.
    pub fn resultant(t: &'a [f64], a: &'a [f64]) -> Result<Self, SignalError> {
        if t.len() != a.len() {
            return Err(SignalError::LengthMismatch {
                time: t.len(),
                accel: a.len(),
            });
        }
        if t.len() < 2 {
            return Err(SignalError::TooShort(t.len()));
        }
        for (i, (&ti, &ai)) in t.iter().zip(a).enumerate() {
            if !ti.is_finite() {
                return Err(SignalError::NotFinite {
                    index: i,
                    column: "time",
                    value: ti,
                });
            }
            if !ai.is_finite() {
                return Err(SignalError::NotFinite {
                    index: i,
                    column: "acceleration",
                    value: ai,
                });
            }
            if i > 0 && ti <= t[i - 1] {
                return Err(SignalError::NonIncreasingTime {
                    index: i,
                    t_s: ti,
                    previous_s: t[i - 1],
                });
            }
            if ai < 0.0 {
                return Err(SignalError::Negative {
                    index: i,
                    value: ai,
                });
            }
        }
        Ok(Signal { t, a })
    }

    pub(crate) fn t(&self) -> &'a [f64] {
        self.t
    }

    pub(crate) fn a(&self) -> &'a [f64] {
        self.a
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Never true: a signal has at least two samples.
    pub fn is_empty(&self) -> bool {
        false
    }

    pub fn duration(&self) -> f64 {
        self.t[self.t.len() - 1] - self.t[0]
    }

    pub fn peak(&self) -> f64 {
        self.a.iter().copied().fold(0.0, f64::max)
    }

    /// Cumulative trapezoidal integral ∫ a dt from the first sample (g·s).
    pub(crate) fn cumulative_integral(&self) -> Vec<f64> {
        // The segments' areas first, free of each other, then their running sum: the same
        // additions in the same order as summing segment by segment.
        let mut v: Vec<f64> = std::iter::once(0.0)
            .chain(
                self.t
                    .windows(2)
                    .zip(self.a.windows(2))
                    .map(|(t, a)| 0.5 * (a[0] + a[1]) * (t[1] - t[0])),
            )
            .collect();
        let mut sum = 0.0;
        for x in &mut v {
            sum += *x;
            *x = sum;
        }
        v
    }
}

pub(crate) fn check_window(w: f64) -> Result<(), SignalError> {
    if w.is_finite() && w > 0.0 {
        Ok(())
    } else {
        Err(SignalError::BadWindow(w))
    }
}
