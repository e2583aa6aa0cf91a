//! `fsm` command line: parse the arguments and hand them to the library's command layer.
//! Exit status: 0 success, 1 error, 2 bad arguments, 3 a required validation criterion failed
//! under `fsm run --check`.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = fsm::cli::Cli::parse();
    match fsm::cli::dispatch(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", fsm::cmd::render_error(&err));
            if err.downcast_ref::<fsm::cmd::CheckFailed>().is_some() {
                std::process::ExitCode::from(fsm::cmd::EXIT_CHECK_FAILED)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}
