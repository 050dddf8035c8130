//! The `panofleet` command line: run scenes headless (and, as features land, benchmark,
//! capture and train).

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
