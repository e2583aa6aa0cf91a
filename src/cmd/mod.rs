//! The command layer: each subcommand turns its raw flags into validated settings, calls the
//! library, and prints. This is the CLI edge, where errors become `anyhow` reports.

pub mod calibrate;
pub mod converge;
pub mod extract;
pub mod fit_occupant;
pub mod ingest;
pub mod metrics;
pub mod pipeline_args;
pub mod report;
pub mod run;
pub mod simulate;
pub mod synth;

use crate::cli::{Cli, Command};

pub fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(a) => run::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Extract(a) => extract::run(a),
        Command::Metrics(a) => metrics::run(a),
        Command::FitOccupant(a) => fit_occupant::run(a),
        Command::Report(a) => report::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Converge(a) => converge::run(a),
    }
}

/// One line per stage: what ran, how long, what it wrote.
pub(crate) fn print_summary(
    p: &crate::pipeline::Pipeline,
    reports: &[crate::pipeline::StageReport],
) {
    for r in reports {
        let outs: Vec<String> = r
            .outputs
            .iter()
            .map(|o| match o.rows {
                Some(n) => format!("{} ({n} rows)", o.path),
                None => o.path.clone(),
            })
            .collect();
        eprintln!(
            "{:>10}  {:<6} {:>7.2} s  {}",
            r.stage,
            r.status,
            r.seconds,
            outs.join(", ")
        );
    }
    eprintln!("outputs in {}", p.output_dir().display());
}
