//! Fusing whole capture folders (`panofleet fuse`): every sequence found in a folder, read
//! frame by frame and fused through the front door ([`crate::fusion`]) with sequence `k` of
//! the folder as stream `k`, into one volume.

use std::path::Path;
use std::time::Instant;

use panofleet_engine::resources::Parallelism;
use serde::{Deserialize, Serialize};

use crate::capture::reader::{DatasetError, ReadOptions, Sequence, find_sequences};
use crate::depth::DepthModel;
use crate::frame::{FrameKey, PosedImage};
use crate::fusion::{FrameFusion, FusionError, FusionSettings};
use crate::integrate::IntegrationOptions;
use crate::pose_drift::PoseSource;
use crate::volume::{MemoryUsage, TsdfConfig, TsdfVolume};

/// Settings of a whole-sequence fusion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FuseOptions {
    /// The volume.
    pub volume: TsdfConfig,
    /// Integration.
    pub integration: IntegrationOptions,
    /// Depth source.
    pub depth: DepthModel,
    /// Pose source.
    pub poses: PoseSource,
    /// Seed of depth noise and pose drift.
    pub seed: u64,
    /// Pixels with these labels are ignored (e.g. `[7]`, the camera operator).
    pub ignore_labels: Vec<u8>,
    /// Use every n-th frame (1 = all).
    pub stride: usize,
    /// At most this many frames (after the stride).
    pub max_frames: Option<usize>,
    /// Reader settings.
    pub read: ReadOptions,
}

impl FuseOptions {
    /// The front door's settings of these options.
    pub fn fusion_settings(&self) -> FusionSettings {
        FusionSettings {
            integration: self.integration,
            depth: self.depth,
            poses: self.poses,
            seed: self.seed,
            ignore_labels: self.ignore_labels.clone(),
        }
    }
}

impl Default for FuseOptions {
    fn default() -> Self {
        Self {
            volume: TsdfConfig::default(),
            integration: IntegrationOptions::default(),
            depth: DepthModel::GroundTruth,
            poses: PoseSource::GroundTruth,
            seed: 0,
            ignore_labels: Vec::new(),
            stride: 1,
            max_frames: None,
            read: ReadOptions::default(),
        }
    }
}

/// What a fusion did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FuseReport {
    /// Frames integrated.
    pub frames: usize,
    /// Seconds reading and decoding images.
    pub read_seconds: f64,
    /// Seconds in the depth source (noise, estimator).
    pub depth_seconds: f64,
    /// Seconds integrating.
    pub integrate_seconds: f64,
    /// Memory of the volume afterwards.
    pub memory: Option<MemoryUsage>,
}

/// Fuses the sequence in `dir` into `volume` (several sequences may share one volume);
/// `progress(done, total)` is called after every frame.
pub fn fuse_into(
    volume: &mut TsdfVolume,
    sequence: &Sequence,
    sequence_id: u64,
    options: &FuseOptions,
    parallelism: &Parallelism,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<FuseReport, DatasetError> {
    let picked: Vec<usize> = (0..sequence.len())
        .step_by(options.stride.max(1))
        .take(options.max_frames.unwrap_or(usize::MAX))
        .collect();
    if options.depth.reads_depth() && !sequence.has_depth() {
        return Err(DatasetError::Settings(format!(
            "{}: the sequence has colour but no depth/, and the depth source `{}` reads depth; fuse it with depth from colour (`--depth stereo`, or `depth: Stereo()`)",
            sequence.root.display(),
            options.depth.name()
        )));
    }
    let mut fusion = FrameFusion::new(options.fusion_settings()).map_err(|e| match e {
        FusionError::Settings(message) => DatasetError::Settings(message),
        other => DatasetError::Settings(other.to_string()),
    })?;
    let mut report = FuseReport::default();
    for (done, &i) in picked.iter().enumerate() {
        let t0 = Instant::now();
        let frame = sequence.read_frame(i)?;
        let t1 = Instant::now();
        let path = sequence.frames[i].main_file().to_path_buf();
        let key = FrameKey {
            stream: sequence_id,
            image: i as u64,
        };
        let fused = fusion
            .fuse(volume, &PosedImage::of_frame(&frame), key, parallelism)
            .map_err(|e| match e {
                FusionError::Depth(source) => DatasetError::Depth {
                    path: path.clone(),
                    source,
                },
                FusionError::Frame(source) => DatasetError::Frame {
                    path: path.clone(),
                    source,
                },
                FusionError::Settings(message) => DatasetError::Settings(message),
            })?;
        report.read_seconds += (t1 - t0).as_secs_f64();
        report.depth_seconds += fused.source_seconds;
        report.integrate_seconds += fused.integrate_seconds;
        report.frames += 1;
        progress(done + 1, picked.len());
    }
    report.memory = Some(volume.memory());
    Ok(report)
}

/// Fuses every sequence found in `dir` ([`find_sequences`]: one sequence folder, or a
/// capture folder with several) into a new volume.
pub fn fuse_sequence(
    dir: &Path,
    options: &FuseOptions,
    parallelism: &Parallelism,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(TsdfVolume, FuseReport), DatasetError> {
    let mut volume = TsdfVolume::new(options.volume)?;
    let dirs = find_sequences(dir);
    if dirs.is_empty() {
        return Err(if dir.is_dir() {
            DatasetError::MissingFolder {
                path: dir.join("depth"),
            }
        } else {
            DatasetError::MissingFolder {
                path: dir.to_path_buf(),
            }
        });
    }
    let sequences = dirs
        .iter()
        .map(|d| Sequence::open(d, options.read))
        .collect::<Result<Vec<_>, _>>()?;
    let total: usize = sequences
        .iter()
        .map(|s| {
            s.len()
                .div_ceil(options.stride.max(1))
                .min(options.max_frames.unwrap_or(usize::MAX))
        })
        .sum();
    let mut total_report = FuseReport::default();
    let mut before = 0;
    for (k, s) in sequences.iter().enumerate() {
        let r = fuse_into(
            &mut volume,
            s,
            k as u64,
            options,
            parallelism,
            &mut |d, _| progress(before + d, total),
        )?;
        before += r.frames;
        total_report.frames += r.frames;
        total_report.read_seconds += r.read_seconds;
        total_report.depth_seconds += r.depth_seconds;
        total_report.integrate_seconds += r.integrate_seconds;
    }
    total_report.memory = Some(volume.memory());
    Ok((volume, total_report))
}
