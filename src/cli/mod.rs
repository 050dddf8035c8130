//! The `panofleet` command line: argument parsing and dispatch of the subcommands (one file
//! each). It lives in the library so that tests can run it in-process via [`run_with_args`].

mod bench;
mod capture;
mod eval;
mod explore;
mod fuse;
mod inspect;
mod merge;
mod recon_study;
mod reconstruct;
mod run;
mod thetaimu;
mod train;

use clap::{Parser, Subcommand};

/// A deterministic headless simulation engine for robot fleets.
#[derive(Parser, Debug)]
#[command(name = "panofleet", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: boxing the large argument structs would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scene headless and print a summary.
    Run(run::RunArgs),
    /// Run a benchmark sweep (policies × FOVs × agents × instances) and write records,
    /// summaries and plots; a rerun resumes.
    Bench(bench::BenchArgs),
    /// Run a scene and write its cameras' ERP frames, perspective views, depth, labels and
    /// poses (ScanNet/Atlas, nerfstudio, TUM, stella_vslam) and the ground-truth mesh.
    Capture(capture::CaptureArgs),
    /// Join bench folders (the shards of a job array) into one.
    Merge(merge::MergeArgs),
    /// Summarise a Theta-IMU recording (video_meta.pb3): counts, rates, time span, gaps;
    /// `--csv imu|frames` dumps it.
    Inspect(inspect::InspectArgs),
    /// Record IMU + 360° video in the Theta-IMU format (video_meta.pb3, frames, t_s true and
    /// estimated; `--euroc` for Kalibr/EuRoC tools).
    Thetaimu(thetaimu::ThetaImuArgs),
    /// Train the DCC policy from a config (LaCAM imitation, then DQN); resumes from the run
    /// folder's checkpoint. Needs a build with `--features train`.
    Train(train::TrainArgs),
    /// Run a scene with mapping and write each map's mesh, the ground truth, the metrics
    /// (F-score against the culled ground truth) and a top-down picture.
    Reconstruct(reconstruct::ReconstructArgs),
    /// Fuse a capture / ScanNet / Atlas folder into a TSDF volume and write its mesh (PLY).
    Fuse(fuse::FuseArgs),
    /// Compare a predicted mesh with a ground-truth mesh: accuracy, completeness, precision,
    /// recall, F-score, Chamfer distance.
    Eval(eval::EvalArgs),
    /// Run (or resume) the thesis's reconstruction study (§3.4: 360° vs perspective, frames
    /// needed, operator removal, ERP vs views vs faces) and write its document with plots.
    ReconStudy(recon_study::ReconStudyArgs),
    /// Explore a building with fleets of several sizes (planners, MAPF policies) and write
    /// coverage against time, speed-up, F-score, collisions and bytes sent (resumable);
    /// `--doc` writes the study's document, `--render run.gif` draws one run.
    Explore(explore::ExploreArgs),
}

/// A failure of a subcommand, printed as one message.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Building the simulation failed (scene, plugin or schedule).
    #[error("{0}")]
    Sim(#[from] crate::engine::sim::SimError),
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
    /// A benchmark sweep or merge failed.
    #[error("{0}")]
    Bench(#[from] crate::bench::BenchError),
    /// A capture failed.
    #[error("{0}")]
    Capture(#[from] panofleet_capture::session::CaptureError),
}

/// Runs the command line with the process's arguments; errors are printed, exit code 2.
pub fn main() -> std::process::ExitCode {
    match Cli::try_parse() {
        Ok(cli) => match dispatch(cli) {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::ExitCode::from(2)
            }
        },
        Err(e) => {
            let _ = e.print();
            std::process::ExitCode::from(if e.use_stderr() { 2 } else { 0 })
        }
    }
}

/// Runs the command line with explicit arguments (the first is the program name), as tests
/// do; argument errors come back as [`CliError::Usage`].
pub fn run_with_args<I, T>(args: I) -> Result<(), CliError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = Cli::try_parse_from(args).map_err(|e| CliError::Usage(e.to_string()))?;
    dispatch(cli)
}

fn dispatch(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Run(args) => run::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Capture(args) => capture::run(args),
        Command::Merge(args) => merge::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Thetaimu(args) => thetaimu::run(args),
        Command::Train(args) => train::run(args),
        Command::Reconstruct(args) => reconstruct::run(args),
        Command::Fuse(args) => fuse::run(args),
        Command::Eval(args) => eval::run(args),
        Command::ReconStudy(args) => recon_study::run(args),
        Command::Explore(args) => explore::run(args),
    }
}
