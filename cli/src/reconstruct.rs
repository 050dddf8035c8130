//! `panofleet reconstruct <scene.ron> --out DIR`: runs the scene with mapping on (the scene's
//! `mapping` entry, or the defaults when it has none) and writes each map's mesh, the ground
//! truth, the metrics against the culled ground truth (eval.json, eval.md) and a top-down
//! picture; see docs/mapping.md.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use panofleet_engine::scene::PluginSection;
use panofleet_mapping::reconstruct::{ReconstructOptions, reconstruct};
use panofleet_mapping::spec::{FusedImages, mapping_spec};
use panofleet_reconstruction::stereo::StereoSettings;
use panofleet_reconstruction::{DepthModel, SensorPreset, TsdfConfig};

use super::CliError;
use panofleet::prelude::*;
use panofleet_engine::io::{Input, check_output_folder};

/// Where fused depth comes from, on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DepthArg {
    /// The renderer's depth.
    GroundTruth,
    /// Kinect v1 noise (Nguyen et al. 2012).
    KinectV1,
    /// Depth from colour alone: multi-view stereo with the default settings (the sphere sweep
    /// on ERP frames, the plane sweep on pinhole frames); a scene's `mapping.depth:
    /// Stereo(...)` sets them.
    Stereo,
}

impl DepthArg {
    /// The depth source this argument names.
    pub fn model(self) -> DepthModel {
        match self {
            DepthArg::GroundTruth => DepthModel::GroundTruth,
            DepthArg::KinectV1 => DepthModel::Sensor(SensorPreset::KinectV1),
            DepthArg::Stereo => DepthModel::Stereo(StereoSettings::default()),
        }
    }
}

/// Checks `--min-weight` (shared by `fuse` and `reconstruct`).
pub fn check_min_weight(w: f32) -> Result<(), CliError> {
    if w >= 0.0 && w.is_finite() {
        Ok(())
    } else {
        Err(CliError::Usage(format!(
            "--min-weight {w}: use 0 (every observed cube) or a positive weight, e.g. 2"
        )))
    }
}

/// The stereo settings of `--stereo '(downsample: 2, hypotheses: 96)'` (the fields of a
/// scene's `depth: Stereo(...)`; the rest keep their defaults), checked.
pub fn stereo_settings(text: &str) -> Result<StereoSettings, CliError> {
    let example = "e.g. --stereo '(downsample: 2, hypotheses: 96)'";
    let settings: StereoSettings = ron::from_str(text)
        .map_err(|e| CliError::Usage(format!("--stereo {text:?}: {e}; {example}")))?;
    settings
        .validate()
        .map_err(|e| CliError::Usage(format!("--stereo {text:?}: {e}")))?;
    Ok(settings)
}

/// Which images of a 360° camera are fused, on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ViewsArg {
    /// The ERP frame, projected spherically.
    Erp,
    /// Its perspective views.
    Views,
    /// Both.
    Both,
}

/// Arguments of `panofleet reconstruct`.
#[derive(Args, Debug)]
pub struct ReconstructArgs {
    /// The scene file (RON) with cameras (and optionally `mapping`).
    scene: PathBuf,
    /// Output folder (must be empty).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Voxel side, metres (overrides the scene's).
    #[arg(long)]
    voxel: Option<f32>,
    /// Depth source (overrides the scene's).
    #[arg(long, value_enum)]
    depth: Option<DepthArg>,
    /// Stereo settings, the fields of `Stereo(...)` in RON, e.g. '(downsample: 2)' (sets
    /// `--depth stereo`).
    #[arg(long, value_name = "RON")]
    stereo: Option<String>,
    /// Which images of 360° cameras are fused (overrides the scene's).
    #[arg(long, value_enum)]
    views: Option<ViewsArg>,
    /// F-score threshold, metres.
    #[arg(long, default_value_t = 0.05)]
    threshold: f32,
    /// Mesh only cubes whose eight corners have more than this weight (observations), to drop
    /// surfaces seen once (e.g. 2 for stereo depth).
    #[arg(long, default_value_t = 0.0)]
    min_weight: f32,
    /// Override the scene's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override the scene's max_steps.
    #[arg(long)]
    max_steps: Option<u32>,
    /// Threads for rendering and fusion (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Runs `panofleet reconstruct`.
pub fn run(args: ReconstructArgs, out: &mut dyn Write) -> Result<(), CliError> {
    check_output_folder(&args.out, &[Input::new("scene", &args.scene)])?;
    if let Some(m) = args.max_steps {
        super::check_max_steps(m)?;
    }
    panofleet_engine::limits::check_threads("--threads", args.threads).map_err(CliError::Usage)?;
    if !(args.threshold > 0.0 && args.threshold.is_finite()) {
        return Err(CliError::Usage(format!(
            "--threshold {}: use a positive distance in metres, e.g. 0.05",
            args.threshold
        )));
    }
    check_min_weight(args.min_weight)?;
    if let Some(v) = args.voxel {
        // The flag's own value is checked here, so that the error names the flag, not the
        // scene file.
        TsdfConfig::with_voxel_size(v)
            .validate()
            .map_err(|e| CliError::Usage(format!("--voxel {v}: {e}")))?;
    }
    let mut scene = Scene::load(&args.scene).map_err(SimError::from)?;
    if let Some(s) = args.seed {
        scene.seed = s;
    }
    if let Some(m) = args.max_steps {
        scene.max_steps = m;
    }
    let parsed = mapping_spec(&scene).map_err(SimError::from)?;
    let defaulted = parsed.is_none();
    let mut mapping = parsed.unwrap_or_default();
    if let Some(v) = args.voxel {
        mapping.voxel = v;
    }
    if let Some(d) = args.depth {
        // A scene that already chose stereo keeps its settings under `--depth stereo`.
        if !(d == DepthArg::Stereo && matches!(mapping.depth, DepthModel::Stereo(_))) {
            mapping.depth = d.model();
        }
    }
    if let Some(text) = &args.stereo {
        if args.depth.is_some_and(|d| d != DepthArg::Stereo) {
            return Err(CliError::Usage(
                "--stereo sets stereo's settings; it cannot go with another --depth".into(),
            ));
        }
        mapping.depth = DepthModel::Stereo(stereo_settings(text)?);
    }
    if let Some(v) = args.views {
        mapping.views = match v {
            ViewsArg::Erp => FusedImages::Erp,
            ViewsArg::Views => FusedImages::Views,
            ViewsArg::Both => FusedImages::Both,
        };
    }
    scene.mapping = Some(PluginSection::of(&mapping));
    // The overrides are checked as the scene's own values are.
    mapping_spec(&scene).map_err(SimError::from)?;
    if defaulted && !args.quiet {
        eprintln!(
            "note: {} has no `mapping` entry; fusing with the defaults (4 cm voxels, ERP frames, ground-truth depth)",
            args.scene.display()
        );
    }
    let mut sim = Sim::builder(scene.clone())
        .add_plugins(panofleet::DefaultPlugins)
        .threads(args.threads)
        .build()?;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(scene.max_steps as u64);
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} reconstruct [{elapsed_precise}] {bar:30} tick {pos}/{len}",
            )
            .expect("template"),
        );
        b
    };
    let mut options = ReconstructOptions::new(&args.out);
    options.eval.threshold = args.threshold;
    options.mesh.min_weight = args.min_weight;
    let result = reconstruct(&mut sim, &scene, &options, &mut |tick, _| {
        bar.set_position(tick as u64)
    })
    .map_err(|e| CliError::Usage(e.to_string()))?;
    bar.finish_and_clear();
    outln!(out, "scene      {}", args.scene.display());
    outln!(out, "out        {}", args.out.display());
    outln!(
        out,
        "fused      {} captures, {} images in {} ticks ({:.1} s fusing)",
        result.stats.captures,
        result.stats.images,
        result.ticks,
        result.stats.seconds
    );
    outln!(
        out,
        "visible    {:.1}% of the ground-truth surface was seen",
        result.visible_fraction * 100.0
    );
    write!(out, "{}", result.to_markdown()).map_err(CliError::Output)?;
    Ok(())
}
