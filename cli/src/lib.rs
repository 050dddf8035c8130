//! panofleet-cli, the `panofleet` command line: argument parsing and dispatch of the subcommands (one file
//! each). It lives in the library so that tests can run it in-process via [`run_with_args`].
//!
//! Standard output: every subcommand writes through the writer it is given, so a closed
//! pipe (`panofleet run scene.ron | head -1`) or a full device is an error value, not a
//! panic. A closed pipe ends the command quietly with exit code 0, as `head`'s upstream
//! tools do when they ignore SIGPIPE: the command's outputs are all written before it
//! prints, so nothing was lost but lines nobody reads. Any other write error (a full disk)
//! is reported on standard error with exit code 2.

/// `writeln!` to the command's output writer; an error returns [`CliError::Output`].
macro_rules! outln {
    ($w:expr) => {
        writeln!($w).map_err($crate::CliError::Output)?
    };
    ($w:expr, $($arg:tt)*) => {
        writeln!($w, $($arg)*).map_err($crate::CliError::Output)?
    };
}

mod bench;
mod capture;
mod eval;
mod eval_depth;
mod eval_traj;
mod explore;
mod fuse;
mod inspect;
mod merge;
mod recon_study;
mod reconstruct;
mod run;
mod thetaimu;
mod train;

use std::io::Write;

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
    /// Depth from colour (multi-view stereo) on a sequence with stored depth, scored against
    /// it: completeness, AbsRel, RMSE, δ < 1.25, overall and per surface kind.
    EvalDepth(eval_depth::EvalDepthArgs),
    /// An estimated camera trajectory against the true one (TUM files), as evo scores them:
    /// ATE RMSE after Sim(3) alignment and per path length, RPE per metre.
    EvalTraj(eval_traj::EvalTrajArgs),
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
    Sim(#[from] panofleet::engine::builder::SimError),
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
    Bench(#[from] panofleet_lab::bench::BenchError),
    /// A capture failed.
    #[error("{0}")]
    Capture(#[from] panofleet_capture::session::CaptureError),
    /// An output path would destroy an input or a file panofleet did not write.
    #[error("{0}")]
    OutputPath(#[from] panofleet_engine::io::OutputError),
    /// Standard output could not be written (a full device; a closed pipe ends quietly).
    #[error("cannot write to standard output: {0}")]
    Output(std::io::Error),
}

impl CliError {
    /// Whether this is the reader of standard output having gone away (`| head`), which
    /// ends the command quietly.
    pub fn is_closed_output(&self) -> bool {
        matches!(self, CliError::Output(e) if e.kind() == std::io::ErrorKind::BrokenPipe)
    }
}

/// `--max-steps M`: at least 1 and at most [`panofleet_engine::limits::MAX_STEPS`].
fn check_max_steps(m: u32) -> Result<(), CliError> {
    if m == 0 {
        return Err(CliError::Usage("--max-steps must be at least 1".into()));
    }
    if m > panofleet_engine::limits::MAX_STEPS {
        return Err(CliError::Usage(format!(
            "--max-steps {m} is more than the limit of {} ticks; use a shorter episode",
            panofleet_engine::limits::MAX_STEPS
        )));
    }
    Ok(())
}

/// A progress bar over frames (`<what> [elapsed] bar frame n/total (eta)`), hidden when
/// `quiet`.
fn frame_progress(what: &str, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what} [{{elapsed_precise}}] {{bar:30}} frame {{pos}}/{{len}} ({{eta}})"
        ))
        .expect("template"),
    );
    bar
}

/// Writes `value` as pretty JSON to `path` (atomically), marked with `format` (e.g.
/// `panofleet eval v1`) so that a later run may replace it.
fn write_marked_json(
    path: &std::path::Path,
    mut value: serde_json::Value,
    format: &str,
) -> Result<(), CliError> {
    value["format"] = serde_json::Value::from(format);
    let text = serde_json::to_string_pretty(&value).expect("values serialise");
    panofleet_engine::io::write_atomic(path, |w| w.write_all(format!("{text}\n").as_bytes()))
        .map_err(|source| CliError::Write {
            path: path.to_path_buf(),
            source,
        })
}

/// The exit code of a finished command, with its error (if any) written to `stderr`: 0 on
/// success and for a closed standard output, 2 for every other error.
pub fn exit_code(result: &Result<(), CliError>, stderr: &mut dyn Write) -> u8 {
    match result {
        Ok(()) => 0,
        Err(e) if e.is_closed_output() => 0,
        Err(e) => {
            // Nothing more can be done when standard error is closed too.
            let _ = writeln!(stderr, "error: {e}");
            2
        }
    }
}

/// Runs the command line with the process's arguments; errors are printed, exit code 2.
pub fn main() -> std::process::ExitCode {
    match Cli::try_parse() {
        Ok(cli) => {
            let stdout = std::io::stdout();
            let mut out = stdout.lock();
            let result =
                dispatch(cli, &mut out).and_then(|()| out.flush().map_err(CliError::Output));
            std::process::ExitCode::from(exit_code(&result, &mut std::io::stderr()))
        }
        Err(e) => {
            let _ = e.print();
            std::process::ExitCode::from(if e.use_stderr() { 2 } else { 0 })
        }
    }
}

/// Runs the command line with explicit arguments (the first is the program name), as tests
/// do, printing to standard output; argument errors come back as [`CliError::Usage`].
pub fn run_with_args<I, T>(args: I) -> Result<(), CliError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    run_with_args_to(args, &mut out)
}

/// [`run_with_args`] with the command's standard output going to `out`.
pub fn run_with_args_to<I, T>(args: I, out: &mut dyn Write) -> Result<(), CliError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = Cli::try_parse_from(args).map_err(|e| CliError::Usage(e.to_string()))?;
    dispatch(cli, out)?;
    out.flush().map_err(CliError::Output)
}

/// Parses a command line as `panofleet` does, running nothing: `Err` with clap's message for
/// a flag that does not exist, is repeated, or lacks its value (the docs test checks every
/// command of the documentation with it). `--help` and `--version` parse.
pub fn parse_only<I, T>(args: I) -> Result<(), String>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    match Cli::try_parse_from(args) {
        Ok(_) => Ok(()),
        Err(e) if !e.use_stderr() => Ok(()),
        Err(e) => Err(e.to_string()),
    }
}

fn dispatch(cli: Cli, out: &mut dyn Write) -> Result<(), CliError> {
    match cli.command {
        Command::Run(args) => run::run(args, out),
        Command::Bench(args) => bench::run(args, out),
        Command::Capture(args) => capture::run(args, out),
        Command::Merge(args) => merge::run(args, out),
        Command::Inspect(args) => inspect::run(args, out),
        Command::Thetaimu(args) => thetaimu::run(args, out),
        Command::Train(args) => train::run(args, out),
        Command::Reconstruct(args) => reconstruct::run(args, out),
        Command::Fuse(args) => fuse::run(args, out),
        Command::Eval(args) => eval::run(args, out),
        Command::EvalDepth(args) => eval_depth::run(args, out),
        Command::EvalTraj(args) => eval_traj::run(args, out),
        Command::ReconStudy(args) => recon_study::run(args, out),
        Command::Explore(args) => explore::run(args, out),
    }
}
