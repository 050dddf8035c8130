//! `panofleet eval-depth FOLDER`: depth from colour on a sequence with stored depth, scored
//! against it on the same pixels — completeness, AbsRel, RMSE and δ < 1.25, overall and per
//! surface kind (from the labels); the estimator reads only colour and poses.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use panofleet_engine::io::{Input, check_output_file, check_output_folder};
use panofleet_engine::resources::Parallelism;
use panofleet_reconstruction::capture::{ReadOptions, Sequence};
use panofleet_reconstruction::depth_eval::evaluate_depth;
use panofleet_reconstruction::stereo::{StereoDepth, StereoSettings};

use super::CliError;
use super::reconstruct::stereo_settings;

/// Arguments of `panofleet eval-depth`.
#[derive(Args, Debug)]
pub struct EvalDepthArgs {
    /// A sequence folder with colour, poses and the depth to score against (e.g. a
    /// capture's theta/erp or phone).
    folder: PathBuf,
    /// Stereo settings, the fields of `Stereo(...)` in RON, e.g. '(downsample: 2)'.
    #[arg(long, value_name = "RON")]
    stereo: Option<String>,
    /// Use every n-th frame.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// At most this many frames (after the stride).
    #[arg(long)]
    max_frames: Option<usize>,
    /// Write each estimated depth image here as `<stem>.png` (16-bit millimetres, 0 = none;
    /// the folder must be new or empty).
    #[arg(long, value_name = "DIR")]
    depth_out: Option<PathBuf>,
    /// Write the scores as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Replace an existing output file that panofleet did not write.
    #[arg(long)]
    force: bool,
    /// Threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Runs `panofleet eval-depth`.
pub fn run(args: EvalDepthArgs, out: &mut dyn Write) -> Result<(), CliError> {
    panofleet_engine::limits::check_threads("--threads", args.threads).map_err(CliError::Usage)?;
    if args.stride == 0 {
        return Err(CliError::Usage("--stride must be at least 1".into()));
    }
    if let Some(json) = &args.json {
        check_output_file(
            json,
            &[Input::new("sequence folder", &args.folder)],
            args.force,
        )?;
    }
    if let Some(dir) = &args.depth_out {
        check_output_folder(dir, &[Input::new("sequence folder", &args.folder)])?;
        std::fs::create_dir_all(dir).map_err(|source| CliError::Write {
            path: dir.clone(),
            source,
        })?;
    }
    let settings = match &args.stereo {
        Some(text) => stereo_settings(text)?,
        None => StereoSettings::default(),
    };
    let mut stereo = StereoDepth::new(settings).map_err(CliError::Usage)?;
    let sequence = Sequence::open(&args.folder, ReadOptions::default())
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let bar = super::frame_progress("eval-depth", args.quiet);
    let parallelism = Parallelism::with_threads(args.threads);
    let evaluation = evaluate_depth(
        &sequence,
        &mut stereo,
        args.stride,
        args.max_frames,
        args.depth_out.as_deref(),
        &parallelism,
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    )
    .map_err(|e| CliError::Usage(e.to_string()))?;
    bar.finish_and_clear();
    write!(out, "{}", evaluation.to_markdown()).map_err(CliError::Output)?;
    if let Some(path) = &args.json {
        let mut value = evaluation.to_json();
        value["stereo"] = serde_json::to_value(settings).expect("settings serialise");
        super::write_marked_json(path, value, "panofleet eval-depth v1")?;
    }
    Ok(())
}
