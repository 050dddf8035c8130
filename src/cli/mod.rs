//! Argument parsing and dispatch of the `panofleet` subcommands.

mod run;

use clap::{Parser, Subcommand};

/// A deterministic headless simulation engine for robot fleets.
#[derive(Parser, Debug)]
#[command(name = "panofleet", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scene headless and print a summary.
    Run(run::RunArgs),
}

/// A failure of a subcommand, printed as one message.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Building the simulation failed (scene, plugin or schedule).
    #[error("{0}")]
    Sim(#[from] panofleet::engine::sim::SimError),
    /// An output could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The output.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// An argument is wrong.
    #[error("{0}")]
    Usage(String),
}

pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
