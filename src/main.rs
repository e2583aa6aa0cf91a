//! `fsm` command line: parse the arguments and hand them to the library's command layer.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = fsm::cli::Cli::parse();
    match fsm::cmd::dispatch(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", fsm::cmd::render_error(&err));
            std::process::ExitCode::FAILURE
        }
    }
}
