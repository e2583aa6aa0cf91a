//! `fsm metrics <signal.csv>`: HIC15, HIC36, both 3 ms clips and the peak of a resultant
//! acceleration signal, as JSON on stdout.
//!
//! The file's format and its faults (each a bad input naming file, line and column) are
//! [`crate::injury::signal_file`]'s.

use std::path::PathBuf;

use crate::injury::SignalFile;

#[derive(Debug, clap::Args)]
pub(crate) struct MetricsArgs {
    /// CSV with a header row and two columns: time (s), resultant acceleration (g).
    pub(crate) signal: PathBuf,
}

pub fn run(args: MetricsArgs) -> anyhow::Result<()> {
    let m = SignalFile::read(&args.signal)?.metrics()?;
    let json = serde_json::to_value(&m)?;
    outln!("{}", serde_json::to_string_pretty(&json)?)?;
    Ok(())
}
