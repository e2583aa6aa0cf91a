//! A signal file, the input of `fsm metrics`: two columns, time (s) and resultant acceleration
//! (g), one sample a row, times strictly increasing (uneven spacing is fine), after an optional
//! header row: a first line of two numbers is the first sample, not a header. An acceleration
//! beyond ±[`MAX_ACCEL_G`] is no crash signal (a unit mistake, say) and an error naming its line,
//! and every metric is a finite number: a result that is not is an error, never a `null`.
//!
//! Every fault is a [`SignalFileError`] naming the file, and the line and column where there is
//! one: the file's fault, a bad input (exit status 4, docs/exit-codes.md).

use std::path::{Path, PathBuf};

use super::{signal_metrics, SignalError, SignalMetrics};
use crate::delimited::{DelimitedError, Records};

/// Largest acceleration magnitude accepted, g. Head accelerations of crash tests peak in the
/// hundreds of g and a hammer blow in the thousands; 10⁵ g is no crash signal.
pub(crate) const MAX_ACCEL_G: f64 = 1.0e5;

/// A signal file that cannot be used; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub(crate) enum SignalFileError {
    /// The file cannot be read, or a field is not a number.
    #[error(transparent)]
    Read(#[from] DelimitedError),
    #[error("{path}: empty file (expected two columns: time s, resultant acceleration g)")]
    Empty { path: PathBuf },
    #[error(
        "{path}: line {line}: expected two columns (time s, resultant acceleration g), found {found}"
    )]
    FirstRow {
        path: PathBuf,
        line: u64,
        found: usize,
    },
    #[error("{path}: line {line}: expected 2 fields, found {found}")]
    LongRow {
        path: PathBuf,
        line: u64,
        found: usize,
    },
    #[error("{path}: line {line}, column `{column}`: {value:e} g is beyond any crash signal (|a| ≤ {max:e} g); is it in g?", max = MAX_ACCEL_G)]
    BeyondCrash {
        path: PathBuf,
        line: u64,
        column: String,
        value: f64,
    },
    /// A sample the metrics cannot take, by its line.
    #[error("{path}: line {line}: {source}")]
    Sample {
        path: PathBuf,
        line: usize,
        #[source]
        source: SignalError,
    },
    /// The signal as a whole (too short, coarser than a window).
    #[error("{path}: {source}")]
    Signal {
        path: PathBuf,
        #[source]
        source: SignalError,
    },
    #[error("{path}: {metric} is not a finite number (the signal's values overflow it)")]
    NotFiniteMetric { path: PathBuf, metric: &'static str },
}

/// The samples of a signal file and the line each came from.
#[derive(Debug)]
pub(crate) struct SignalFile {
    path: PathBuf,
    pub(crate) t: Vec<f64>,
    pub(crate) a: Vec<f64>,
    pub(crate) lines: Vec<usize>,
}

impl SignalFile {
    /// Read the samples of `path`.
    pub(crate) fn read(path: &Path) -> Result<SignalFile, SignalFileError> {
        let file = Records::read(path)?;
        let Some((first, rest)) = file.records().split_first() else {
            return Err(SignalFileError::Empty {
                path: path.to_path_buf(),
            });
        };
        if first.len() != 2 {
            return Err(SignalFileError::FirstRow {
                path: path.to_path_buf(),
                line: first.line,
                found: first.len(),
            });
        }
        // A first line of two numbers is data: the file has no header.
        let headerless = (0..2).all(|i| file.number(first, i, "").is_ok());
        let (names, samples) = if headerless {
            (
                vec!["time".to_string(), "acceleration".to_string()],
                file.records(),
            )
        } else {
            (first.texts(), rest)
        };
        let (mut t, mut a, mut lines) = (Vec::new(), Vec::new(), Vec::new());
        for record in samples {
            if record.len() > 2 {
                return Err(SignalFileError::LongRow {
                    path: path.to_path_buf(),
                    line: record.line,
                    found: record.len(),
                });
            }
            t.push(file.number(record, 0, &names[0])?);
            let g = file.number(record, 1, &names[1])?;
            if g.abs() > MAX_ACCEL_G {
                return Err(SignalFileError::BeyondCrash {
                    path: path.to_path_buf(),
                    line: record.line,
                    column: names[1].clone(),
                    value: g,
                });
            }
            a.push(g);
            lines.push(record.line as usize);
        }
        Ok(SignalFile {
            path: path.to_path_buf(),
            t,
            a,
            lines,
        })
    }

    /// HIC15, HIC36, both 3 ms clips and the peak, each a finite number; an error of a sample
    /// names its line.
    pub(crate) fn metrics(&self) -> Result<SignalMetrics, SignalFileError> {
        let m = signal_metrics(&self.t, &self.a).map_err(|e| self.locate(e))?;
        match first_non_finite(&m) {
            Some(metric) => Err(SignalFileError::NotFiniteMetric {
                path: self.path.clone(),
                metric,
            }),
            None => Ok(m),
        }
    }

    /// An error of sample `i` names the sample's line of the file.
    fn locate(&self, e: SignalError) -> SignalFileError {
        let path = self.path.clone();
        match e {
            SignalError::NotFinite { index, .. }
            | SignalError::NonIncreasingTime { index, .. }
            | SignalError::Negative { index, .. } => SignalFileError::Sample {
                path,
                line: self.lines.get(index).copied().unwrap_or(0),
                source: e,
            },
            _ => SignalFileError::Signal { path, source: e },
        }
    }
}

/// The first metric that is not finite (JSON would print it as `null`).
fn first_non_finite(m: &SignalMetrics) -> Option<&'static str> {
    [
        ("hic15", m.hic15.value),
        ("hic36", m.hic36.value),
        ("clip3ms_continuous", m.clip3ms_continuous),
        ("clip3ms_cumulative", m.clip3ms_cumulative),
        ("peak_g", m.peak_g),
    ]
    .into_iter()
    .find(|(_, v)| !v.is_finite())
    .map(|(n, _)| n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of(text: &[u8]) -> SignalFileError {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("signal.csv");
        std::fs::write(&p, text).unwrap();
        match SignalFile::read(&p).and_then(|s| s.metrics()) {
            Ok(_) => panic!("{} was read", String::from_utf8_lossy(text)),
            Err(e) => e,
        }
    }

    #[test]
    fn malformed_signal_files_are_named_by_line_and_column() {
        for (text, want) in [
            (
                &b"time_s,accel_g\n0,1\n0.001,fast\n"[..],
                "signal.csv: line 3, column `accel_g`: `fast` is not a number",
            ),
            (
                b"time_s,accel_g\n0,1\n0.001\n",
                "signal.csv: line 3, column `accel_g`: missing",
            ),
            (b"0,1\n0.001,2,3\n", "signal.csv: line 2: expected 2 fields, found 3"),
            (b"0,1\nx,2\n", "line 2, column `time`: `x` is not a number"),
            (b"", "signal.csv: empty file"),
            (b"\n \n", "signal.csv: empty file"),
            (
                b"t\n0\n",
                "signal.csv: line 1: expected two columns (time s, resultant acceleration g), found 1",
            ),
            (
                b"t,a\n0,1\n0.001,2e5\n",
                "signal.csv: line 3, column `a`: 2e5 g is beyond any crash signal (|a| ≤ 1e5 g); is it in g?",
            ),
            (
                b"t,a\n0,1\n0.001,2\n0.001,3\n",
                "signal.csv: line 4: sample 2: time 0.001 s does not increase",
            ),
            (
                b"t,a\n0,1\n0.001,-2\n",
                "signal.csv: line 3: sample 1: resultant acceleration -2 g is negative",
            ),
            (b"t,a\n0,1\n", "signal.csv: a signal needs at least two samples, got 1"),
        ] {
            let e = error_of(text).to_string();
            assert!(e.contains(want), "{}: {e}", String::from_utf8_lossy(text));
        }
    }

    #[test]
    fn a_metric_that_is_not_finite_is_named() {
        let hic = |value| crate::injury::Hic {
            value,
            t1_s: 0.0,
            t2_s: 0.015,
        };
        let mut m = SignalMetrics {
            hic15: hic(1.0),
            hic36: hic(1.0),
            clip3ms_continuous: 1.0,
            clip3ms_cumulative: 1.0,
            peak_g: 1.0,
        };
        assert_eq!(first_non_finite(&m), None);
        m.clip3ms_cumulative = f64::INFINITY;
        assert_eq!(first_non_finite(&m), Some("clip3ms_cumulative"));
        m.hic36 = hic(f64::NAN);
        assert_eq!(first_non_finite(&m), Some("hic36"));
    }

    #[test]
    fn samples_keep_their_lines_with_or_without_a_header() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("signal.csv");
        std::fs::write(&p, "t,a\r\n0,1\r\n\r\n0.001,2\r\n").unwrap();
        let s = SignalFile::read(&p).unwrap();
        assert_eq!(
            (s.t, s.a, s.lines),
            (vec![0.0, 0.001], vec![1.0, 2.0], vec![2, 4])
        );
        std::fs::write(&p, "0,1\n0.001,2\n").unwrap();
        assert_eq!(SignalFile::read(&p).unwrap().lines, vec![1, 2]);
    }
}
