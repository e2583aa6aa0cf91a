//! `fsm` command line: parse the arguments and hand them to the library's command layer, which
//! also maps an error to the exit status (`fsm::cmd`, docs/exit-codes.md).

use clap::Parser;

fn main() -> std::process::ExitCode {
    fsm::cmd::exit_status(fsm::cli::dispatch(fsm::cli::Cli::parse()))
}
