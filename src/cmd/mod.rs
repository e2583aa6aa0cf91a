//! The command layer: each subcommand turns its raw flags into validated settings, calls the
//! library, and prints. This is the CLI edge, where errors become `anyhow` reports, and where
//! an error becomes the exit status ([`exit_status`], `docs/exit-codes.md`):
//!
//! | status | meaning |
//! |---|---|
//! | 0 | success; also when stdout is closed early (`fsm … \| head`) |
//! | 1 | any other failure (writing outputs, a stage that cannot finish) |
//! | 2 | usage: unknown flag, missing or malformed argument (clap) |
//! | 3 | `fsm run --check` (or `[verdict] check`): a required validation criterion failed |
//! | 4 | bad input: the pipeline file, its settings, a raw table, a vehicle model, pulse or signal file, a training or parameter table, or an argument's value cannot be used; the message names the file, row, column or setting |
//! | 5 | the output folder is being written by another run and `--no-wait` was given |
//!
//! Commands print with [`outln!`] and [`out!`], which return a write error instead of
//! panicking as `println!` does on a closed pipe.

/// `println!` to a locked stdout that returns the write error (a closed pipe) instead of
/// panicking; the error ends the command quietly with status 0 ([`exit_status`]).
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)
    }};
}

/// `print!` as [`outln!`].
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($arg)*)
    }};
}

pub(crate) mod approx_check;
pub(crate) mod calibrate;
pub(crate) mod converge;
pub(crate) mod curves;
pub(crate) mod export;
pub(crate) mod extract;
pub(crate) mod fit_occupant;
pub(crate) mod ingest;
pub(crate) mod loyo;
pub(crate) mod metrics;
pub(crate) mod optimise;
pub(crate) mod pipeline_args;
pub(crate) mod report;
pub mod run;
pub(crate) mod simulate;
pub(crate) mod synth;

use crate::layout;

/// Exit status of any failure without a status of its own.
pub(crate) const EXIT_FAILURE: u8 = 1;
/// Exit status of a bad input: a file, setting or argument value that cannot be used.
pub(crate) const EXIT_BAD_INPUT: u8 = 4;
/// Exit status of a run whose output folder another run holds (`--no-wait`).
pub(crate) const EXIT_LOCKED: u8 = 5;

/// How a command ends: its error, if any, on stderr as `error: …` with its causes, and the
/// exit status of the table in the module doc. A closed stdout (`fsm … | head -1`) is not an
/// error: the reader has what it wanted, so the command ends quietly with status 0.
pub fn exit_status(result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) if is_broken_pipe(&err) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", render_error(&err));
            std::process::ExitCode::from(exit_code(&err))
        }
    }
}

/// Whether an error is a write to a closed pipe.
fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// The exit status of an error: the first of its causes that has one of its own, else
/// [`EXIT_FAILURE`].
pub(crate) fn exit_code(err: &anyhow::Error) -> u8 {
    use crate::pipeline::PipelineError as P;
    for cause in err.chain() {
        if cause.is::<CheckFailed>() {
            return EXIT_CHECK_FAILED;
        }
        let pipeline = cause
            .downcast_ref::<P>()
            .or_else(|| cause.downcast_ref::<Box<P>>().map(|b| &**b));
        match pipeline {
            Some(P::Locked { .. }) => return EXIT_LOCKED,
            Some(P::Cds(e)) if cds_bad_input(e) => return EXIT_BAD_INPUT,
            Some(P::Vehicle(e)) if vehicle_bad_input(e) => return EXIT_BAD_INPUT,
            Some(
                P::Settings(_)
                | P::MissingRaw(_)
                | P::RawNotAFolder(_)
                | P::OutputPath { .. }
                | P::ForeignOutput { .. },
            ) => return EXIT_BAD_INPUT,
            _ => {}
        }
        if cause.is::<crate::pipeline::SettingsError>()
            || cause.is::<BadInput>()
            || cause.is::<crate::injury::SignalFileError>()
            || cause.is::<crate::vehicle::simulate::SpeedOutOfRange>()
            || cause
                .downcast_ref::<crate::cds::CdsError>()
                .is_some_and(cds_bad_input)
            || cause
                .downcast_ref::<crate::vehicle::VehicleError>()
                .is_some_and(vehicle_bad_input)
        {
            return EXIT_BAD_INPUT;
        }
    }
    EXIT_FAILURE
}

/// A command's argument value or input file it cannot use, where the library's own error does
/// not tell a bad input from a failure (exit 4).
#[derive(Debug, thiserror::Error)]
pub(crate) enum BadInput {
    /// An argument's value outside what the command takes; the message names the flag.
    #[error("{0}")]
    Argument(String),
    /// An input file, with the error that names it and says what is wrong with it.
    #[error(transparent)]
    File(Box<dyn std::error::Error + Send + Sync>),
}

impl BadInput {
    /// Any failure of reading or parsing an input file, as the file's fault.
    pub(crate) fn file(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        BadInput::File(e.into())
    }
}

/// Whether a vehicle error is a model file's, a pulse file's or a setting's.
fn vehicle_bad_input(e: &crate::vehicle::VehicleError) -> bool {
    use crate::vehicle::VehicleError as V;
    matches!(
        e,
        V::Read { .. }
            | V::Parse { .. }
            | V::Model { .. }
            | V::Settings(_)
            | V::SpeedSetting(_)
            | V::Options(_)
            | V::SimOptions { .. }
            | V::Spec { .. }
            | V::PulseFile { .. }
    )
}

/// Whether an ingest error is the raw data's (or its settings') rather than the program's own.
fn cds_bad_input(e: &crate::cds::CdsError) -> bool {
    use crate::cds::CdsError as C;
    !matches!(
        e,
        C::Internal(_) | C::Write(_) | C::Unbalanced { .. } | C::ExportBug(_)
    )
}

/// An error and its causes on one line, `error: context: cause: …`, each cause once: library
/// errors often show their source in their own message too (`{path}: {source}`), so a cause
/// already part of the text before it is not repeated.
pub(crate) fn render_error(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let msg = cause.to_string();
        if msg.is_empty() || text.contains(&msg) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&msg);
    }
    text
}

/// How a command that ran a pipeline ends: the closing summary, the JSON, the gate.
pub(crate) struct Finish {
    pub(crate) quiet: bool,
    pub(crate) json: bool,
    pub(crate) check: bool,
}

/// A required validation criterion failed and the run was asked to gate on them (exit 3).
#[derive(Debug, thiserror::Error)]
#[error("{n} required validation criteria failed ({names}); see {summary}", n = .failed.len(), names = .failed.join(", "))]
pub(crate) struct CheckFailed {
    pub(crate) failed: Vec<String>,
    pub(crate) summary: std::path::PathBuf,
}

/// Exit status of a run whose required criteria failed under `--check`.
pub(crate) const EXIT_CHECK_FAILED: u8 = 3;

/// The closing summary of a finished run (verdicts, outputs, time), `summary.json` on stdout with
/// `json`, and the check: an error when a required criterion failed and `check` is set.
pub(crate) fn finish(
    p: &crate::pipeline::Pipeline,
    reports: &[crate::pipeline::StageReport],
    t0: std::time::Instant,
    f: &Finish,
) -> anyhow::Result<()> {
    let dir = p.output_dir();
    let path = dir.join(layout::SUMMARY_JSON);
    let summary = crate::report::summary::read(&path)?;
    if f.json {
        let text = std::fs::read_to_string(&path)?;
        out!("{text}")?;
    }
    if !f.quiet {
        eprintln!(
            "{}",
            closing_summary(&summary, reports, &dir, t0.elapsed().as_secs_f64())
        );
    }
    if f.check && summary.fails_check() {
        return Err(CheckFailed {
            failed: summary.required_failed.clone(),
            summary: path,
        }
        .into());
    }
    Ok(())
}

/// After a failed run: the folder still holds the previous run (or nothing), never a part.
pub(crate) fn say_nothing_changed(p: &crate::pipeline::Pipeline, quiet: bool) {
    if quiet {
        return;
    }
    let dir = p.output_dir();
    if dir.join(layout::MANIFEST).is_file() {
        eprintln!(
            "nothing of this run was kept: {} holds the previous run, unchanged",
            dir.display()
        );
    } else {
        eprintln!(
            "nothing of this run was kept: {} was not written",
            dir.display()
        );
    }
}

/// `verdict: FAIL …`, one line per criterion, the report's files, the stages and the time.
pub(crate) fn closing_summary(
    s: &crate::report::summary::Summary,
    reports: &[crate::pipeline::StageReport],
    dir: &std::path::Path,
    seconds: f64,
) -> String {
    use crate::report::verdict::Status;
    let mut out = String::new();
    let failed = s.required_failed.len();
    out.push_str(&format!(
        "\nverdict: {}{}\n",
        s.verdict.to_uppercase(),
        if failed > 0 {
            format!(
                " — {failed} required criteri{} did not pass",
                if failed == 1 { "on" } else { "a" }
            )
        } else {
            String::new()
        }
    ));
    if s.synthetic {
        out.push_str("  (synthetic sample, not NASS CDS data)\n");
    }
    for v in &s.criteria {
        let mark = match v.status {
            Status::Pass => "pass",
            Status::Fail => "FAIL",
            Status::Unavailable => "n/a ",
        };
        let detail = match v.status {
            Status::Unavailable => v.note.clone().unwrap_or_default(),
            _ => v.counts(),
        };
        out.push_str(&format!(
            "  {mark}  {}{}: {detail}\n",
            v.name,
            if v.required { " (required)" } else { "" }
        ));
    }
    if let (Some(n), Some(m3)) = (s.headline.annual_occupants, s.headline.mais3plus_occupants) {
        out.push_str(&format!(
            "harm: {} MAIS 3+ occupants a year of {}{}{}\n",
            crate::report::frame::count(m3),
            crate::report::frame::count(n),
            s.headline
                .expected_deaths
                .map_or(String::new(), |d| format!(
                    ", {} deaths",
                    crate::report::frame::count(d)
                )),
            s.headline
                .harm_fatal_equivalents
                .map_or(String::new(), |h| format!(
                    ", {} fatal equivalents",
                    crate::report::frame::count(h)
                ))
        ));
    }
    let ran = reports.iter().filter(|r| r.status == "ran").count();
    let cached = reports.iter().filter(|r| r.status == "cached").count();
    out.push_str(&format!(
        "outputs: {} (report.html, summary.json{})\n",
        dir.display(),
        if dir.join(layout::WHATIF_HTML).is_file() {
            ", whatif.html"
        } else {
            ""
        }
    ));
    out.push_str(&format!(
        "time: {seconds:.1} s ({ran} stages ran, {cached} reused)"
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file (os error 2)");
        let e = crate::pipeline::SettingsError::Read {
            path: "p.toml".into(),
            source: io,
        };
        let text = render_error(&anyhow::Error::new(e).context("loading the pipeline"));
        assert_eq!(
            text,
            "loading the pipeline: cannot read pipeline file p.toml: No such file (os error 2)"
        );
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(render_error(&plain), "outer: inner");
    }
}
