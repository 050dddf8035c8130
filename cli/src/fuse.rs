//! `panofleet fuse <folder> --out mesh.ply`: fuses a folder in the layout `panofleet capture`
//! writes (one sequence, or a capture root with several; ScanNet / Atlas folders from other
//! tools too) into one TSDF volume and writes its mesh, with a progress bar.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use panofleet_engine::io::{Input, check_output_file};
use panofleet_engine::resources::Parallelism;
use panofleet_reconstruction::{FuseOptions, MeshOptions, TsdfConfig, extract_mesh, fuse_sequence};
use panofleet_render::SemanticLabel;

use super::CliError;
use super::reconstruct::{DepthArg, check_min_weight, stereo_settings};
use panofleet_reconstruction::DepthModel;

/// Arguments of `panofleet fuse`.
#[derive(Args, Debug)]
pub struct FuseArgs {
    /// A sequence folder (color/, depth/, pose/, intrinsics.txt; or an ERP folder) or a
    /// capture root holding several.
    folder: PathBuf,
    /// The mesh to write (binary PLY).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Voxel side, metres.
    #[arg(long, default_value_t = 0.04)]
    voxel: f32,
    /// Truncation distance, voxels.
    #[arg(long, default_value_t = 3.0)]
    truncation: f32,
    /// Depth source (`stereo`: from colour alone; the folder needs no depth/).
    #[arg(long, value_enum, default_value_t = DepthArg::GroundTruth)]
    depth: DepthArg,
    /// Stereo settings, the fields of `Stereo(...)` in RON, e.g. '(downsample: 2)' (needs
    /// `--depth stereo`).
    #[arg(long, value_name = "RON")]
    stereo: Option<String>,
    /// Mesh only cubes whose eight corners have more than this weight (observations), to drop
    /// surfaces seen once.
    #[arg(long, default_value_t = 0.0)]
    min_weight: f32,
    /// Carve free space along the rays.
    #[arg(long)]
    carve: bool,
    /// Pixels with these labels are ignored (comma-separated names, e.g. robot,operator).
    #[arg(long, value_delimiter = ',')]
    ignore_labels: Vec<String>,
    /// Use every n-th frame.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// At most this many frames (after the stride).
    #[arg(long)]
    max_frames: Option<usize>,
    /// Seed of depth noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Replace an existing output file that panofleet did not write.
    #[arg(long)]
    force: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Runs `panofleet fuse`.
pub fn run(args: FuseArgs, out: &mut dyn Write) -> Result<(), CliError> {
    panofleet_engine::limits::check_threads("--threads", args.threads).map_err(CliError::Usage)?;
    check_output_file(
        &args.out,
        &[Input::new("capture folder", &args.folder)],
        args.force,
    )?;
    check_min_weight(args.min_weight)?;
    if args.stride == 0 {
        return Err(CliError::Usage("--stride must be at least 1".into()));
    }
    let mut ignore = Vec::new();
    for name in &args.ignore_labels {
        let Some(l) = SemanticLabel::ALL
            .iter()
            .find(|l| l.name() == name.as_str())
        else {
            let names: Vec<&str> = SemanticLabel::ALL.iter().map(|l| l.name()).collect();
            return Err(CliError::Usage(format!(
                "--ignore-labels: there is no label {name:?}; use some of: {}",
                names.join(", ")
            )));
        };
        ignore.push(*l as u8);
    }
    let mut options = FuseOptions {
        volume: TsdfConfig {
            voxel_size: args.voxel,
            truncation_voxels: args.truncation,
            max_weight: None,
        },
        depth: match &args.stereo {
            Some(text) if args.depth == DepthArg::Stereo => {
                DepthModel::Stereo(stereo_settings(text)?)
            }
            Some(_) => {
                return Err(CliError::Usage(
                    "--stereo sets stereo's settings; add --depth stereo".into(),
                ));
            }
            None => args.depth.model(),
        },
        seed: args.seed,
        ignore_labels: ignore,
        stride: args.stride,
        max_frames: args.max_frames,
        ..Default::default()
    };
    options.integration.carve_free_space = args.carve;
    options
        .volume
        .validate()
        .map_err(|e| CliError::Usage(format!("--voxel / --truncation: {e}")))?;
    let parallelism = Parallelism::with_threads(args.threads);
    let bar = super::frame_progress("fuse", args.quiet);
    let (volume, report) =
        fuse_sequence(&args.folder, &options, &parallelism, &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        })
        .map_err(|e| CliError::Usage(e.to_string()))?;
    bar.finish_and_clear();
    if report.frames == 0 {
        return Err(CliError::Usage(format!(
            "{}: no frame was fused (check --stride and --max-frames)",
            args.folder.display()
        )));
    }
    let mesh = extract_mesh(
        &volume,
        &MeshOptions {
            min_weight: args.min_weight,
        },
        &parallelism,
    );
    if mesh.is_empty() {
        let why = match options.depth {
            DepthModel::Stereo(s) => format!(
                "stereo gave no depth that {} observations confirm: a frame needs earlier frames {}–{} m away that see the same surfaces (too few frames, frames without overlap, or a --stride too long), or lower --min-weight",
                args.min_weight, s.min_baseline, s.max_baseline
            ),
            _ => "no depth value lay within the sensor's range and the volume (all-zero depth, depth beyond the range, or every pixel ignored)".to_string(),
        };
        return Err(CliError::Usage(format!(
            "{}: {} frames were fused but the map has no surface: {why}; nothing was written",
            args.folder.display(),
            report.frames
        )));
    }
    mesh.write_ply(&args.out)
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let memory = volume.memory();
    outln!(
        out,
        "fused      {} frames ({:.1} s reading, {:.1} s depth, {:.1} s integrating)",
        report.frames,
        report.read_seconds,
        report.depth_seconds,
        report.integrate_seconds
    );
    outln!(
        out,
        "map        {} blocks, {:.1} MB, {:.2} m² of surface{}",
        memory.blocks,
        memory.megabytes(),
        mesh.area(),
        memory
            .bytes_per_square_metre(mesh.area())
            .map_or(String::new(), |b| format!(" ({:.0} bytes per m²)", b))
    );
    outln!(
        out,
        "mesh       {} ({} triangles)",
        args.out.display(),
        mesh.len()
    );
    Ok(())
}
