//! `fsm metrics <signal.csv>`: HIC15, HIC36, both 3 ms clips and the peak of a resultant
//! acceleration signal, as JSON on stdout.
//!
//! The CSV has two columns, time (s) and resultant acceleration (g), one sample a row, times
//! strictly increasing (uneven spacing is fine), after an optional header row: a first line of
//! two numbers is the first sample, not a header. An acceleration beyond ±[`MAX_ACCEL_G`] is no
//! crash signal (a unit mistake, say) and an error naming its line, and every metric printed is
//! a finite number: a result that is not is an error, never a `null`.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};

use crate::injury::{signal_metrics, SignalError};

#[derive(Debug, clap::Args)]
pub struct MetricsArgs {
    /// CSV with a header row and two columns: time (s), resultant acceleration (g).
    pub signal: PathBuf,
}

/// Largest acceleration magnitude accepted, g. Head accelerations of crash tests peak in the
/// hundreds of g and a hammer blow in the thousands; 10⁵ g is no crash signal.
pub const MAX_ACCEL_G: f64 = 1.0e5;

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
    println!("{}", serde_json::to_string_pretty(&json)?);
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
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines().enumerate().peekable();
    let Some((_, first)) = lines.peek().copied() else {
        bail!(
            "{}: empty file (expected two columns: time s, resultant acceleration g)",
            path.display()
        );
    };
    let first: Vec<&str> = first.split(',').map(str::trim).collect();
    if first.len() != 2 {
        bail!(
            "{}: line 1: expected two columns (time s, resultant acceleration g), found {}",
            path.display(),
            first.len()
        );
    }
    // A first line of two numbers is data: the file has no header.
    let headerless = first.iter().all(|f| f.parse::<f64>().is_ok());
    let names: Vec<String> = if headerless {
        vec!["time".into(), "acceleration".into()]
    } else {
        lines.next();
        first.iter().map(|s| s.to_string()).collect()
    };
    let (mut t, mut a, mut at) = (Vec::new(), Vec::new(), Vec::new());
    for (k, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != 2 {
            bail!(
                "{}: line {}: expected 2 fields, found {}",
                path.display(),
                k + 1,
                fields.len()
            );
        }
        for (col, (field, out)) in [(fields[0], &mut t), (fields[1], &mut a)]
            .into_iter()
            .enumerate()
        {
            let v: f64 = field.parse().map_err(|_| {
                anyhow::anyhow!(
                    "{}: line {}, column `{}`: `{field}` is not a number",
                    path.display(),
                    k + 1,
                    names[col]
                )
            })?;
            out.push(v);
        }
        let g = a[a.len() - 1];
        if g.abs() > MAX_ACCEL_G {
            bail!(
                "{}: line {}, column `{}`: {g:e} g is beyond any crash signal (|a| ≤ {MAX_ACCEL_G:e} g); is it in g?",
                path.display(),
                k + 1,
                names[1]
            );
        }
        at.push(k + 1);
    }
    Ok(SignalFile { t, a, lines: at })
}
