//! The `marionette` command line.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    cli::prepare_env(&args);
    cli::init_logging(args.verbose);
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line that names what went wrong, never a panic.
            eprintln!("marionette: {}", cli::one_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
