//! The command layer: each subcommand turns its raw flags into validated settings, calls the
//! library, and prints. This is the CLI edge, where errors become `anyhow` reports.

pub mod calibrate;
pub mod converge;
pub mod curves;
pub mod extract;
pub mod fit_occupant;
pub mod ingest;
pub mod loyo;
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
        Command::Loyo(a) => loyo::run(a),
        Command::Curves(a) => curves::run(a),
    }
}

/// An error and its causes on one line, `error: context: cause: …`, each cause once: library
/// errors often show their source in their own message too (`{path}: {source}`), so a cause
/// already part of the text before it is not repeated.
pub fn render_error(err: &anyhow::Error) -> String {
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
