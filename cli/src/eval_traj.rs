//! `panofleet eval-traj EST GT`: an estimated camera trajectory against the true one (both TUM
//! files), as `evo` scores them — ATE RMSE after Sim(3) (Umeyama) alignment and as a share of
//! the path, and the relative pose error per metre; prints a table and writes JSON on request.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use panofleet_engine::io::{Input, check_output_file};
use panofleet_reconstruction::capture::read_tum;
use panofleet_reconstruction::{Alignment, TrajectoryOptions, evaluate_trajectory};

use super::CliError;

/// How the estimate is aligned to the truth.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum AlignArg {
    /// Rotation, translation and scale (evo's `-as`).
    Sim3,
    /// Rotation and translation (evo's `-a`).
    Se3,
    /// As it is.
    None,
}

/// Arguments of `panofleet eval-traj`.
#[derive(Args, Debug)]
pub struct EvalTrajArgs {
    /// The estimated trajectory (TUM: `timestamp tx ty tz qx qy qz qw` a line, camera to world).
    estimated: PathBuf,
    /// The true trajectory (TUM), e.g. a capture's `theta/erp/trajectory.tum`.
    ground_truth: PathBuf,
    /// How the estimate is aligned before the errors are taken.
    #[arg(long, value_enum, default_value_t = AlignArg::Sim3)]
    align: AlignArg,
    /// The largest time difference of two associated poses, seconds.
    #[arg(long, default_value_t = 0.01)]
    max_time_diff: f64,
    /// The stretch of path of the relative pose error, metres.
    #[arg(long, default_value_t = 1.0)]
    delta: f64,
    /// Write the scores as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Replace an existing output file that panofleet did not write.
    #[arg(long)]
    force: bool,
}

/// Runs `panofleet eval-traj`.
pub fn run(args: EvalTrajArgs, out: &mut dyn Write) -> Result<(), CliError> {
    if let Some(json) = &args.json {
        check_output_file(
            json,
            &[
                Input::new("estimated trajectory", &args.estimated),
                Input::new("true trajectory", &args.ground_truth),
            ],
            args.force,
        )?;
    }
    let read = |p: &PathBuf| read_tum(p).map_err(|e| CliError::Usage(e.to_string()));
    let estimated = read(&args.estimated)?;
    let truth = read(&args.ground_truth)?;
    let options = TrajectoryOptions {
        alignment: match args.align {
            AlignArg::Sim3 => Alignment::Sim3,
            AlignArg::Se3 => Alignment::Se3,
            AlignArg::None => Alignment::None,
        },
        max_time_diff: args.max_time_diff,
        delta: args.delta,
    };
    let report = evaluate_trajectory(&estimated, &truth, &options).map_err(|e| {
        CliError::Usage(format!(
            "{} against {}: {e}",
            args.estimated.display(),
            args.ground_truth.display()
        ))
    })?;
    write!(out, "{}", report.to_markdown()).map_err(CliError::Output)?;
    if let Some(path) = &args.json {
        let value = serde_json::to_value(&report).expect("reports serialise");
        super::write_marked_json(path, value, "panofleet eval-traj v1")?;
    }
    Ok(())
}
