//! `fsm metrics <signal.csv>`: HIC15, HIC36, both 3 ms clips and the peak of a resultant
//! acceleration signal, as JSON on stdout.
//!
//! The CSV has two columns, time (s) and resultant acceleration (g), one sample a row, times
//! strictly increasing (uneven spacing is fine), after an optional header row: a first line of
//! two numbers is the first sample, not a header. An acceleration beyond ±[`MAX_ACCEL_G`] is no
//! crash signal (a unit mistake, say) and an error naming its line, and every metric printed is
//! a finite number: a result that is not is an error, never a `null`.

use anyhow::bail;
use std::path::{Path, PathBuf};

use crate::delimited::Records;
use crate::injury::{signal_metrics, SignalError};

#[derive(Debug, clap::Args)]
pub(crate) struct MetricsArgs {
    /// CSV with a header row and two columns: time (s), resultant acceleration (g).
    pub(crate) signal: PathBuf,
}

/// Largest acceleration magnitude accepted, g. Head accelerations of crash tests peak in the
/// hundreds of g and a hammer blow in the thousands; 10⁵ g is no crash signal.
pub(crate) const MAX_ACCEL_G: f64 = 1.0e5;

pub fn run(args: MetricsArgs) -> anyhow::Result<()> {
    let signal = read_signal(&args.signal)?;
    let (t, a) = (&signal.t, &signal.a);
    let m = signal_metrics(t, a).map_err(|e| locate(&args.signal, &signal.lines, e))?;
    let json = serde_json::to_value(&m)?;
    if let Some(field) = first_non_finite(&m) {
        bail!(
            "{}: {field} is not a finite number (the signal's values overflow it)",
            args.signal.display()
        );
    }
    outln!("{}", serde_json::to_string_pretty(&json)?)?;
    Ok(())
}

/// The first metric that is not finite (JSON would print it as `null`).
fn first_non_finite(m: &crate::injury::SignalMetrics) -> Option<&'static str> {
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

/// An error of sample `i` names the sample's line of the file.
fn locate(path: &Path, lines: &[usize], e: SignalError) -> anyhow::Error {
    let line = |i: usize| lines.get(i).copied().unwrap_or(0);
    match &e {
        SignalError::NotFinite { index, .. }
        | SignalError::NonIncreasingTime { index, .. }
        | SignalError::Negative { index, .. } => {
            anyhow::anyhow!("{}: line {}: {e}", path.display(), line(*index))
        }
        _ => anyhow::anyhow!("{}: {e}", path.display()),
    }
}

/// The samples of a signal file and the line each came from.
struct SignalFile {
    t: Vec<f64>,
    a: Vec<f64>,
    lines: Vec<usize>,
}

fn read_signal(path: &Path) -> anyhow::Result<SignalFile> {
    let file = Records::read(path)?;
    let Some((first, rest)) = file.records().split_first() else {
        bail!(
            "{}: empty file (expected two columns: time s, resultant acceleration g)",
            path.display()
        );
    };
    if first.len() != 2 {
        bail!(
            "{}: line {}: expected two columns (time s, resultant acceleration g), found {}",
            path.display(),
            first.line,
            first.len()
        );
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
    let (mut t, mut a, mut at) = (Vec::new(), Vec::new(), Vec::new());
    for record in samples {
        if record.len() > 2 {
            bail!(
                "{}: line {}: expected 2 fields, found {}",
                path.display(),
                record.line,
                record.len()
            );
        }
        t.push(file.number(record, 0, &names[0])?);
        let g = file.number(record, 1, &names[1])?;
        if g.abs() > MAX_ACCEL_G {
            bail!(
                "{}: line {}, column `{}`: {g:e} g is beyond any crash signal (|a| ≤ {MAX_ACCEL_G:e} g); is it in g?",
                path.display(),
                record.line,
                names[1]
            );
        }
        a.push(g);
        at.push(record.line as usize);
    }
    Ok(SignalFile { t, a, lines: at })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of(text: &[u8]) -> String {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("signal.csv");
        std::fs::write(&p, text).unwrap();
        match read_signal(&p) {
            Ok(_) => panic!("{} was read", String::from_utf8_lossy(text)),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn malformed_signal_files_are_named_by_line_and_column() {
        let e = error_of(b"time_s,accel_g\n0,1\n0.001,fast\n");
        assert!(
            e.contains("signal.csv: line 3, column `accel_g`: `fast` is not a number"),
            "{e}"
        );
        let e = error_of(b"time_s,accel_g\n0,1\n0.001\n");
        assert!(
            e.contains("signal.csv: line 3, column `accel_g`: missing"),
            "{e}"
        );
        let e = error_of(b"0,1\n0.001,2,3\n");
        assert!(
            e.contains("signal.csv: line 2: expected 2 fields, found 3"),
            "{e}"
        );
        let e = error_of(b"0,1\nx,2\n");
        assert!(
            e.contains("line 2, column `time`: `x` is not a number"),
            "{e}"
        );
        let e = error_of(b"");
        assert!(e.contains("signal.csv: empty file"), "{e}");
        let e = error_of(b"\n \n");
        assert!(e.contains("signal.csv: empty file"), "{e}");
    }

    #[test]
    fn samples_keep_their_lines_with_or_without_a_header() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("signal.csv");
        std::fs::write(&p, "t,a\r\n0,1\r\n\r\n0.001,2\r\n").unwrap();
        let s = read_signal(&p).unwrap();
        assert_eq!(
            (s.t, s.a, s.lines),
            (vec![0.0, 0.001], vec![1.0, 2.0], vec![2, 4])
        );
        std::fs::write(&p, "0,1\n0.001,2\n").unwrap();
        assert_eq!(read_signal(&p).unwrap().lines, vec![1, 2]);
    }
}
