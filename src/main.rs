//! The `panofleet` command line (see `panofleet --help`); the implementation is
//! `panofleet::cli`.

fn main() -> std::process::ExitCode {
    panofleet::cli::main()
}
