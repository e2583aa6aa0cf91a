//! The command-line surface: one subcommand per file under `cmd/`, each with its own flags, and
//! the dispatch from a parsed command line to its file (the top floor: `cmd` never sees this).
//!
//! Exit status (`docs/exit-codes.md`; chosen from the error in [`crate::cmd::exit_status`]):
//! 0 success, also when stdout is closed early; 1 another failure; 2 a usage error (clap);
//! 3 a required validation criterion failed under `fsm run --check`; 4 a bad input (pipeline
//! file, settings, raw table, model, pulse or signal file, or argument value); 5 the output folder is locked by
//! another run and `--no-wait` was given.

use clap::{Parser, Subcommand};

use crate::cmd;

#[derive(Debug, Parser)]
#[command(
    name = "fsm",
    version,
    about = "Fleet systems model: harm in the frontal crash environment"
)]
pub struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Run a pipeline: every stage from raw CDS files to the report.
    Run(cmd::run::RunArgs),
    /// Run only the ingest stage of a pipeline (occupants, ledger, quarantine).
    Ingest(cmd::ingest::IngestArgs),
    /// Write the synthetic sample (real CSV layout) used as the embedded default.
    Synth(cmd::synth::SynthArgs),
    /// Simulate one barrier or head-on crash and print its pulse features as JSON.
    Simulate(cmd::simulate::SimulateArgs),
    /// Fit a vehicle model's springs to one or more measured barrier pulses.
    Extract(cmd::extract::ExtractArgs),
    /// Injury metrics (HIC15/36, 3 ms clips, peak) of an acceleration signal.
    Metrics(cmd::metrics::MetricsArgs),
    /// Fit the occupant approximating functions from the surrogate or from test results.
    FitOccupant(cmd::fit_occupant::FitOccupantArgs),
    /// Rebuild the validation report from a run's existing outputs.
    Report(cmd::report::ReportArgs),
    /// Fit the field-fitted quantities on the fit years and write their table.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Harm totals of a finished run on finer and coarser speed grids.
    Converge(cmd::converge::ConvergeArgs),
    /// Hold a finished run's approximating functions against the surrogate on the grid's pulses.
    ApproxCheck(cmd::approx_check::ApproxCheckArgs),
    /// Leave-one-year-out: refit the field calibration without each year, judge it on that year.
    Loyo(cmd::loyo::LoyoArgs),
    /// Compare the chest risk-curve sets out of sample (fit years against check years).
    Curves(cmd::curves::CurvesArgs),
    /// The stiffness factor(s) minimising harm, each design re-simulated (grid, then optimiser).
    Optimise(cmd::optimise::OptimiseArgs),
    /// A run's tables as CSV files, with the data dictionary, for readers without Parquet.
    Export(cmd::export::ExportArgs),
}

/// Run the parsed command.
pub fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(a) => cmd::run::run(a),
        Command::Ingest(a) => cmd::ingest::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Extract(a) => cmd::extract::run(a),
        Command::Metrics(a) => cmd::metrics::run(a),
        Command::FitOccupant(a) => cmd::fit_occupant::run(a),
        Command::Report(a) => cmd::report::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Converge(a) => cmd::converge::run(a),
        Command::ApproxCheck(a) => cmd::approx_check::run(a),
        Command::Loyo(a) => cmd::loyo::run(a),
        Command::Curves(a) => cmd::curves::run(a),
        Command::Export(a) => cmd::export::run(a),
        Command::Optimise(a) => cmd::optimise::run(a),
    }
}
