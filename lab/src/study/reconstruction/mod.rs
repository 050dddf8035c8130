//! The thesis's reconstruction studies (§3.4, Figure 3.6) with our numbers, written as a
//! document (`panofleet recon-study`): a camera operator walks one loop of the thesis-sized
//! room carrying a 360° camera (and, in a second walk, is in its picture) and a 72° phone; the
//! frames are captured once ([`run_capture`]), then random subsets of them are fused (TSDF)
//! and scored (F-score at 5 cm against the ground truth culled to what the loop saw), for
//! ground-truth depth, for Kinect v1 noise and for depth from colour alone (multi-view stereo:
//! the sphere sweep on the ERP, the plane sweep on the views, the faces and the phone — the
//! thesis's condition):
//!
//! - 360° against perspective at equal numbers of raw frames (the ERP through its four views,
//!   the ERP fused directly, the phone);
//! - the frames needed to come within 5 % of the best F-score, and ERP frames per m²;
//! - camera-operator removal: unfiltered, the cube face the operator stands in dropped (the
//!   thesis's filter), the operator's pixels masked by their label;
//! - the ERP fused directly against its four views and its six cube faces: F-score and time.
//!
//! Every fusion is one line of `results.jsonl` in the study folder; a rerun resumes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use panofleet_capture::CaptureRig;
use panofleet_capture::session::{CaptureError, CaptureOptions, run_capture};
use panofleet_capture::spec::{
    CameraKindSpec, OperatorSpec, ScanSpec, ViewsSpec, camera_specs, cameras_section,
};
use panofleet_engine::io::{
    FolderLock, JsonLinesAppender, LockError, fingerprint, read_json_lines,
};
use panofleet_engine::prelude::*;
use panofleet_engine::rng::stream;
use panofleet_mapping::ground_truth_mesh;
use panofleet_reconstruction::capture::ReadOptions;
use panofleet_reconstruction::capture::WriteOptions;
use panofleet_reconstruction::stereo::StereoSettings;
use panofleet_reconstruction::{
    ColouredMesh, DatasetError, DepthFrame, DepthModel, EvalOptions, Frame, FrameFusion, FrameKey,
    FusionSettings, IntegrationOptions, MeshOptions, PoseSource, PosedImage, SensorPreset,
    Sequence, TsdfConfig, TsdfVolume, VisibilityCuller, evaluate_meshes, extract_mesh,
};
use panofleet_render::SemanticLabel;
use rand::seq::index::sample;
use serde::{Deserialize, Serialize};

mod report;

use report::write_report;

/// The thesis's numbers this study sets ours beside.
pub mod thesis {
    /// Peak F-score of the 360° camera (Atlas on RGB, real LiDAR ground truth).
    pub const PEAK_FSCORE: f64 = 0.297;
    /// Raw ERP frames needed for a near-optimal mesh.
    pub const ERP_FRAMES_NEEDED: usize = 100;
    /// Perspective frames needed for a near-optimal mesh.
    pub const PERSPECTIVE_FRAMES_NEEDED: usize = 400;
    /// ERP frames per square metre.
    pub const ERP_PER_SQUARE_METRE: f64 = 3.34;
    /// The test room's floor area, m² (4.4 m × 6.8 m).
    pub const ROOM_AREA: f64 = 29.92;
}

/// Stereo's meshes keep only cubes whose eight corners gathered more than this weight per
/// whole sphere of images fused (weight: the sum of stereo's per-pixel confidences over the
/// images that saw them; an ERP frame is one sphere, a 90° view a sixth, the phone's 72° frame
/// 0.09): a surface that a share of the images looking its way agree on, not a mismatch seen a
/// few times. The threshold grows with the images' total solid angle because that is how
/// often a walk sees each surface (on the study loop's ERP frames the same share gives the
/// same precision at 120 and 240 frames). Ground-truth and sensor depth keep every observed
/// cube.
pub const STEREO_MIN_WEIGHT_PER_SPHERE: f64 = 0.08;

/// Why the study could not run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The scene.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The capture of the frames.
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// Reading the captured frames.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The scene is not a study scene.
    #[error("{scene}: {message}; {fix}")]
    Setup {
        /// The scene file.
        scene: String,
        /// What is missing.
        message: String,
        /// How to fix it.
        fix: String,
    },
    /// Another run holds the study folder, or it cannot be locked.
    #[error(transparent)]
    Lock(#[from] LockError),
    /// A file could not be read or written.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The evaluation.
    #[error("evaluation: {0}")]
    Eval(String),
}

/// How to run the study.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// The study scene (a 360° camera named `theta` with six views and a phone named
    /// `phone`, both carried round the room).
    pub scene: PathBuf,
    /// The study folder: captured frames and `results.jsonl` (large; not for the repository).
    pub out: PathBuf,
    /// The document to write.
    pub doc: PathBuf,
    /// The folder of its plots.
    pub plots: PathBuf,
    /// Subset sizes of the 360° camera, raw frames (the whole loop is always added).
    pub erp_frames: Vec<usize>,
    /// Subset sizes of the phone, raw frames (the whole loop is always added).
    pub phone_frames: Vec<usize>,
    /// Random draws per subset size.
    pub draws: usize,
    /// Random draws per subset size of the stereo rows (a hundred times slower to fuse).
    pub stereo_draws: usize,
    /// Voxel side, metres.
    pub voxel: f32,
    /// The depth sources fused (each a set of rows).
    pub depths: Vec<Depth>,
    /// The ways of fusing the loop that are run (rows of the others already in the study
    /// folder are still reported).
    pub images: Vec<Images>,
    /// Threads (results do not depend on it).
    pub threads: usize,
}

impl StudyOptions {
    /// The defaults for `scene`, into `out`, writing `doc`.
    pub fn new(
        scene: impl Into<PathBuf>,
        out: impl Into<PathBuf>,
        doc: impl Into<PathBuf>,
    ) -> Self {
        let doc = doc.into();
        let plots = doc.with_extension("");
        Self {
            scene: scene.into(),
            out: out.into(),
            doc,
            plots,
            erp_frames: vec![2, 5, 10, 20, 50, 100, 200],
            phone_frames: vec![2, 5, 10, 20, 50, 100, 200, 400],
            draws: 3,
            stereo_draws: 3,
            voxel: 0.04,
            depths: Depth::ALL.to_vec(),
            images: Images::ALL.to_vec(),
            threads: 2,
        }
    }
}

/// Which images of the loop are fused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Images {
    /// The 360° camera's four horizontal views (the thesis's pipeline).
    FourViews,
    /// The ERP frames, fused spherically.
    ErpDirect,
    /// The six cube faces.
    SixFaces,
    /// The 72° phone.
    Phone,
    /// Four views of the walk with the operator in the picture, unfiltered.
    OperatorUnfiltered,
    /// The same without the cube face the operator stands in (the thesis's filter).
    OperatorFaceDropped,
    /// The same with the operator's pixels masked by their label.
    OperatorMasked,
}

impl Images {
    /// Legend text.
    pub fn label(self) -> &'static str {
        match self {
            Images::FourViews => "360°: four 90° views",
            Images::ErpDirect => "360°: ERP fused directly",
            Images::SixFaces => "360°: six cube faces",
            Images::Phone => "phone (72°)",
            Images::OperatorUnfiltered => "operator in view: unfiltered",
            Images::OperatorFaceDropped => "operator: its cube face dropped (thesis)",
            Images::OperatorMasked => "operator: its pixels masked (labels)",
        }
    }

    fn is_phone(self) -> bool {
        self == Images::Phone
    }

    /// Every way of fusing, in the order the study runs them.
    pub const ALL: [Images; 7] = [
        Images::ErpDirect,
        Images::FourViews,
        Images::Phone,
        Images::OperatorUnfiltered,
        Images::OperatorFaceDropped,
        Images::OperatorMasked,
        Images::SixFaces,
    ];

    /// The name of a group of ways on the command line: `erp`, `four-views`, `phone`,
    /// `operator` (its three ways) or `six-faces`.
    pub fn group(self) -> &'static str {
        match self {
            Images::ErpDirect => "erp",
            Images::FourViews => "four-views",
            Images::Phone => "phone",
            Images::OperatorUnfiltered | Images::OperatorFaceDropped | Images::OperatorMasked => {
                "operator"
            }
            Images::SixFaces => "six-faces",
        }
    }
}

/// Where fused depth comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Depth {
    /// The renderer's depth.
    GroundTruth,
    /// Kinect v1 noise.
    KinectV1,
    /// Depth from colour alone: multi-view stereo with its default settings (the sphere
    /// sweep on ERP frames, the plane sweep on pinhole images), never the renderer's depth.
    Stereo,
}

impl Depth {
    /// Every depth source, in the page's order.
    pub const ALL: [Depth; 3] = [Depth::GroundTruth, Depth::KinectV1, Depth::Stereo];

    fn label(self) -> &'static str {
        match self {
            Depth::GroundTruth => "ground-truth depth",
            Depth::KinectV1 => "Kinect v1 depth noise",
            Depth::Stereo => "depth from colour (stereo)",
        }
    }

    /// The name on the command line and in plot file names.
    pub fn slug(self) -> &'static str {
        match self {
            Depth::GroundTruth => "ground-truth",
            Depth::KinectV1 => "kinect-v1",
            Depth::Stereo => "stereo",
        }
    }

    /// The source named `name` (a [`Depth::slug`]).
    pub fn from_slug(name: &str) -> Option<Depth> {
        Depth::ALL.into_iter().find(|d| d.slug() == name)
    }

    fn model(self) -> DepthModel {
        match self {
            Depth::GroundTruth => DepthModel::GroundTruth,
            Depth::KinectV1 => DepthModel::Sensor(SensorPreset::KinectV1),
            Depth::Stereo => DepthModel::Stereo(StereoSettings::default()),
        }
    }
}

/// One fusion of the study (a line of `results.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fusion {
    /// What was fused.
    pub images: Images,
    /// Depth source.
    pub depth: Depth,
    /// Raw frames (ERP captures or phone frames).
    pub frames: usize,
    /// Which random draw.
    pub draw: usize,
    /// Images fused (views, faces or frames).
    pub fused_images: usize,
    /// F-score at 5 cm.
    pub fscore: f64,
    /// Precision at 5 cm.
    pub precision: f64,
    /// Recall at 5 cm.
    pub recall: f64,
    /// Accuracy, metres (∞ for an empty mesh; written as null, read back as ∞).
    #[serde(deserialize_with = "null_is_infinite")]
    pub accuracy: f64,
    /// Completeness, metres (∞ for an empty mesh; written as null, read back as ∞).
    #[serde(deserialize_with = "null_is_infinite")]
    pub completeness: f64,
    /// Wall time integrating, seconds (not deterministic).
    pub integrate_seconds: f64,
    /// Wall time in the depth source (stereo's matching; the noise model's), seconds (not
    /// deterministic; absent in rows written before it was kept).
    #[serde(default)]
    pub depth_seconds: Option<f64>,
    /// Memory of the map, MB.
    pub megabytes: f64,
}

/// JSON has no ∞: serde_json writes it as null, which reads back as ∞ here.
fn null_is_infinite<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

type Key = (Images, Depth, usize, usize);

impl Fusion {
    fn key(&self) -> Key {
        (self.images, self.depth, self.frames, self.draw)
    }
}

/// The loop's frames on disk.
struct Captured {
    erp: Sequence,
    views: Sequence,
    phone: Sequence,
    operator_views: Sequence,
    /// Views per ERP frame (6) and the index of the face the operator stands in.
    views_per_frame: usize,
    operator_face: usize,
}

fn file_error(path: &Path) -> impl Fn(String) -> StudyError + '_ {
    move |message| StudyError::File {
        path: path.to_path_buf(),
        message,
    }
}

fn capture_into(scene: &Scene, out: &Path, threads: usize) -> Result<(), StudyError> {
    let cameras = camera_specs(scene).map_err(SimError::from)?.len();
    let resume = out.join(panofleet_capture::session::MANIFEST).exists();
    let write = WriteOptions::default();
    let options = CaptureOptions {
        out: out.to_path_buf(),
        write,
        resume,
        ground_truth_density: None,
        fingerprint: fingerprint(&[
            scene.source.text.as_bytes(),
            format!("{cameras:?}").as_bytes(),
            b"recon-study",
        ]),
    };
    let mut sim = Sim::builder(scene.clone())
        .add_plugins(panofleet::DefaultPlugins)
        .threads(threads)
        .build()?;
    run_capture(&mut sim, scene, &options, &mut |_| {})?;
    Ok(())
}

/// The operator walk: the 360° camera alone, with a camera operator behind it.
fn operator_scene(scene: &Scene) -> Result<Scene, StudyError> {
    let mut cameras = camera_specs(scene).map_err(SimError::from)?;
    cameras.retain(|c| c.name.as_deref() == Some("theta"));
    let operator: OperatorSpec = ron::from_str("()").expect("every operator field has a default");
    cameras[0].operator = Some(operator);
    cameras[0].name = Some("theta-operator".into());
    let mut s = scene.clone();
    s.cameras = Some(cameras_section(&cameras));
    Ok(s)
}

/// Checks the scene has the study's two cameras; returns the phone's sweep (`None`: it
/// points level).
fn check_scene(scene: &Scene, path: &Path) -> Result<Option<ScanSpec>, StudyError> {
    let err = |message: &str, fix: &str| StudyError::Setup {
        scene: path.display().to_string(),
        message: message.into(),
        fix: fix.into(),
    };
    let cameras = camera_specs(scene).map_err(SimError::from)?;
    let theta = cameras
        .iter()
        .find(|c| c.name.as_deref() == Some("theta"))
        .ok_or_else(|| {
            err(
                "there is no 360° camera named `theta`",
                "use scenes/recon-study-room.ron, or name the 360° camera `theta`",
            )
        })?;
    match &theta.kind {
        CameraKindSpec::Erp {
            views: ViewsSpec::Six,
            ..
        } => {}
        _ => {
            return Err(err(
                "camera `theta` must be an ERP camera with `views: Six` (its four horizontal views and six faces are compared)",
                "give it `kind: Erp(views: Six)`",
            ));
        }
    }
    let phone = cameras
        .iter()
        .find(|c| c.name.as_deref() == Some("phone"))
        .ok_or_else(|| {
            err(
                "there is no perspective camera named `phone`",
                "add the 72° phone camera of scenes/recon-study-room.ron",
            )
        })?;
    match phone.kind {
        CameraKindSpec::Perspective { scan, .. } => Ok(scan),
        _ => Err(err(
            "camera `phone` must be a perspective camera",
            "give it `kind: Perspective(fov_deg: 72)`",
        )),
    }
}

/// Opens the captured sequences and finds the operator's face.
fn open(out: &Path) -> Result<Captured, StudyError> {
    let read = ReadOptions::default();
    let erp = Sequence::open(&out.join("capture/theta/erp"), read)?;
    let views = Sequence::open(&out.join("capture/theta/views"), read)?;
    let phone = Sequence::open(&out.join("capture/phone"), read)?;
    let operator_views = Sequence::open(&out.join("capture-operator/theta-operator/views"), read)?;
    let views_per_frame = views.len() / erp.len().max(1);
    // The face the operator stands in: the view with the most operator pixels in frame 0.
    let operator = SemanticLabel::Operator as u8;
    let mut best = (0usize, 0usize);
    for j in 0..views_per_frame.min(4) {
        let f = operator_views.read_frame(j)?;
        let n = f
            .labels
            .as_ref()
            .map_or(0, |l| l.iter().filter(|&&v| v == operator).count());
        if n > best.1 {
            best = (j, n);
        }
    }
    Ok(Captured {
        erp,
        views,
        phone,
        operator_views,
        views_per_frame,
        operator_face: best.0,
    })
}

/// The (stream, sequence, frame index) of the images fused for raw frame `i`; the stream
/// numbers the sequence for the fusion's seeding rule (erp 0, views 1, phone 2, the
/// operator's views 3), so an image gets the same noise in every subset (paired comparisons).
fn images_of(c: &Captured, images: Images, i: usize) -> Vec<(u64, &Sequence, usize)> {
    let v = c.views_per_frame;
    match images {
        Images::ErpDirect => vec![(0, &c.erp, i)],
        Images::FourViews => (0..4).map(|j| (1, &c.views, i * v + j)).collect(),
        Images::SixFaces => (0..v).map(|j| (1, &c.views, i * v + j)).collect(),
        Images::Phone => vec![(2, &c.phone, i)],
        Images::OperatorUnfiltered | Images::OperatorMasked => {
            (0..4).map(|j| (3, &c.operator_views, i * v + j)).collect()
        }
        Images::OperatorFaceDropped => (0..4)
            .filter(|&j| j != c.operator_face)
            .map(|j| (3, &c.operator_views, i * v + j))
            .collect(),
    }
}

/// Fuses the images of `frames` and scores the mesh.
#[allow(clippy::too_many_arguments)]
fn fuse(
    c: &Captured,
    images: Images,
    depth: Depth,
    frames: &[usize],
    volume: TsdfConfig,
    seed: u64,
    ground_truth: &ColouredMesh,
    culler: &VisibilityCuller,
    parallelism: &Parallelism,
) -> Result<(Fusion, usize), StudyError> {
    let mut map = TsdfVolume::new(volume).map_err(|e| StudyError::Eval(e.to_string()))?;
    let mut ignore = vec![SemanticLabel::Robot as u8];
    if images == Images::OperatorMasked {
        ignore.push(SemanticLabel::Operator as u8);
    }
    let mut fusion = FrameFusion::new(FusionSettings {
        integration: IntegrationOptions::default(),
        depth: depth.model(),
        poses: PoseSource::GroundTruth,
        seed,
        ignore_labels: ignore,
    })
    .map_err(|e| StudyError::Eval(e.to_string()))?;
    let (mut fused, mut seconds, mut depth_seconds) = (0usize, 0.0f64, 0.0f64);
    let mut spheres = 0.0f64;
    for &i in frames {
        for (stream, seq, k) in images_of(c, images, i) {
            let frame: Frame = seq.read_frame(k)?;
            spheres += frame.projection.sphere_share();
            let key = FrameKey {
                stream,
                image: k as u64,
            };
            let done = fusion
                .fuse(&mut map, &PosedImage::of_frame(&frame), key, parallelism)
                .map_err(|e| {
                    StudyError::Eval(format!("{}: {e}", seq.frames[k].main_file().display()))
                })?;
            seconds += done.integrate_seconds;
            depth_seconds += done.source_seconds;
            fused += 1;
        }
    }
    let mesh_options = MeshOptions {
        min_weight: match depth {
            Depth::Stereo => (STEREO_MIN_WEIGHT_PER_SPHERE * spheres) as f32,
            Depth::GroundTruth | Depth::KinectV1 => 0.0,
        },
    };
    let mesh = extract_mesh(&map, &mesh_options, parallelism);
    let eval = evaluate_meshes(
        &mesh,
        ground_truth,
        Some(culler),
        &EvalOptions::default(),
        parallelism,
    )
    .map_err(|e| StudyError::Eval(e.to_string()))?;
    Ok((
        Fusion {
            images,
            depth,
            frames: frames.len(),
            draw: 0,
            fused_images: fused,
            fscore: eval.fscore,
            precision: eval.precision,
            recall: eval.recall,
            accuracy: eval.accuracy,
            completeness: eval.completeness,
            integrate_seconds: seconds,
            depth_seconds: Some(depth_seconds),
            megabytes: map.memory().megabytes(),
        },
        fused,
    ))
}

fn read_results(path: &Path) -> Result<Vec<Fusion>, StudyError> {
    // A torn last line (an interrupted append) is cut, and its fusion is done again.
    let lines = read_json_lines(
        path,
        true,
        "a study result",
        "delete the line or the file to redo it",
    )
    .map_err(|e| file_error(path)(e.to_string()))?;
    Ok(lines.records.into_iter().map(|(_, r)| r).collect())
}

/// Runs (or resumes) the study and writes its document and plots; `progress` hears one line
/// per step.
pub fn run_study(options: &StudyOptions, progress: &mut dyn FnMut(&str)) -> Result<(), StudyError> {
    let mut scene = Scene::load(&options.scene).map_err(SimError::from)?;
    let phone_scan = check_scene(&scene, &options.scene)?;
    scene.mapping = None;
    std::fs::create_dir_all(&options.out).map_err(|e| file_error(&options.out)(e.to_string()))?;
    // Held for the whole study: a second study into the folder would lose results.
    let _lock = FolderLock::acquire(&options.out)?;
    progress("capturing the loop (360° camera and phone)");
    capture_into(&scene, &options.out.join("capture"), options.threads)?;
    progress("capturing the loop with the camera operator in the picture");
    capture_into(
        &operator_scene(&scene)?,
        &options.out.join("capture-operator"),
        options.threads,
    )?;
    let captured = open(&options.out)?;
    let parallelism = Parallelism::with_threads(options.threads);
    // The ground truth: the room's static geometry, culled to what the loop's ERP frames saw.
    let sim = Sim::builder(scene.clone())
        .add_plugins(panofleet::DefaultPlugins)
        .build()?;
    let ground_truth = ground_truth_mesh(sim.resource::<CaptureRig>());
    let eval = EvalOptions::default();
    let mut culler = VisibilityCuller::for_mesh(&ground_truth, &eval);
    progress("culling the ground truth to what the loop saw");
    for k in 0..captured.erp.len() {
        let f = captured.erp.read_frame(k)?;
        let mask = f.label_mask(&[SemanticLabel::Robot as u8]);
        culler.observe(
            &DepthFrame {
                colour: None,
                ..f.view(mask.as_deref())
            },
            &parallelism,
        );
    }
    let volume = TsdfConfig {
        voxel_size: options.voxel,
        ..Default::default()
    };
    let results_path = options.out.join("results.jsonl");
    let mut results = read_results(&results_path)?;
    let done: BTreeSet<Key> = results.iter().map(Fusion::key).collect();
    let mut jobs: Vec<(Images, Depth, usize, usize)> = Vec::new();
    let (erp_total, phone_total) = (captured.erp.len(), captured.phone.len());
    for &depth in &options.depths {
        for images in Images::ALL
            .into_iter()
            .filter(|i| options.images.contains(i))
        {
            let (sizes, total) = if images.is_phone() {
                (&options.phone_frames, phone_total)
            } else {
                (&options.erp_frames, erp_total)
            };
            let mut sizes: Vec<usize> = sizes.iter().copied().filter(|&n| n < total).collect();
            sizes.push(total);
            for n in sizes {
                let draws = match (n == total, depth) {
                    (true, _) => 1,
                    (false, Depth::Stereo) => options.stereo_draws.max(1),
                    (false, _) => options.draws.max(1),
                };
                for draw in 0..draws {
                    if !done.contains(&(images, depth, n, draw)) {
                        jobs.push((images, depth, n, draw));
                    }
                }
            }
        }
    }
    let mut appender = JsonLinesAppender::open(&results_path)
        .map_err(|e| file_error(&results_path)(e.to_string()))?;
    let total_jobs = jobs.len();
    for (k, (images, depth, n, draw)) in jobs.into_iter().enumerate() {
        // The same raw frames for every way of fusing a camera's (n, draw) subset.
        let camera = if images.is_phone() { "phone" } else { "theta" };
        let total = if images.is_phone() {
            phone_total
        } else {
            erp_total
        };
        let mut rng = stream(
            scene.seed,
            &format!("study.frames.{camera}"),
            (n * 1000 + draw) as u64,
        );
        let mut frames: Vec<usize> = if n == total {
            (0..total).collect()
        } else {
            sample(&mut rng, total, n).into_vec()
        };
        frames.sort_unstable();
        let (mut fusion, _) = fuse(
            &captured,
            images,
            depth,
            &frames,
            volume,
            scene.seed,
            &ground_truth,
            &culler,
            &parallelism,
        )?;
        fusion.draw = draw;
        progress(&format!(
            "[{}/{total_jobs}] {} ({}), {n} frames, draw {draw}: F = {:.4}",
            k + 1,
            images.label(),
            depth.label(),
            fusion.fscore
        ));
        appender
            .append_synced(&fusion)
            .map_err(|e| file_error(&results_path)(e.to_string()))?;
        results.push(fusion);
    }
    write_report(
        options,
        &results,
        &captured,
        phone_scan,
        culler.visible_fraction(),
    )
}

/// Mean, smallest and largest value over the draws, by raw frames.
#[cfg(test)]
mod tests {
    use super::report::{CaptureCounts, curve, frames_needed, images_arg, report};
    use super::*;

    #[test]
    fn the_page_holds_every_section_its_tables_and_plots() {
        let dir = std::env::temp_dir().join(format!("panofleet-recon-tpl-{}", std::process::id()));
        let options = StudyOptions {
            scene: "scenes/recon-study-room.ron".into(),
            out: dir.join("out"),
            doc: dir.join("doc.md"),
            plots: dir.join("doc"),
            draws: 2,
            stereo_draws: 1,
            erp_frames: vec![5, 20],
            phone_frames: vec![20],
            voxel: 0.04,
            depths: Depth::ALL.to_vec(),
            images: Images::ALL.to_vec(),
            threads: 1,
        };
        let mut results = Vec::new();
        for images in [
            Images::FourViews,
            Images::ErpDirect,
            Images::SixFaces,
            Images::Phone,
            Images::OperatorUnfiltered,
            Images::OperatorFaceDropped,
            Images::OperatorMasked,
        ] {
            for depth in Depth::ALL {
                for (k, frames) in [5usize, 20, 480].into_iter().enumerate() {
                    for draw in 0..2 {
                        let mut r = fusion(frames, draw, 0.5 + 0.1 * k as f64 + 0.01 * draw as f64);
                        r.images = images;
                        r.depth = depth;
                        r.integrate_seconds = 0.01 * frames as f64;
                        if depth == Depth::Stereo {
                            r.depth_seconds = Some(2.0 * frames as f64);
                        }
                        results.push(r);
                    }
                }
            }
        }
        let counts = CaptureCounts {
            erp_frames: 480,
            phone_frames: 960,
            operator_face: 2,
            phone_scan: Some(ScanSpec {
                yaw_deg: 120.0,
                pitch_min_deg: -50.0,
                pitch_max_deg: 50.0,
                ..ScanSpec::default()
            }),
        };
        let page = report(&options, &results, &counts, 0.838).unwrap();
        for part in [
            "ERP 1920×960 at 8 Hz: 480 frames; thesis 484",
            "its heading swings 120° either way of the outward direction (every 6 s) and its pitch between −50° and +50° (every 4.3 s), so it sees the floor, the table top and the ceiling as well as the walls",
            "a phone swinging ±120° in heading every 6 s and −50°…+50° in pitch every 4.3 s",
            "(83.8 % of it)",
            "## Frames needed for a near-optimal mesh (§3.4.2)",
            "| 360°: four 90° views | ground-truth depth | 0.705 | 480 | 16.04 |",
            "| thesis (Atlas, RGB) | – | 0.297 | 100 ERP / 400 perspective | 3.34 |",
            "here the `back` view",
            "| 20 | 0.605 (0.600–0.610) | 0.605 (0.600–0.610) | 0.605 (0.600–0.610) |",
            "| 20 | 0.605 | 0.605 | 0.605 |",
            "| 360°: ERP fused directly | Kinect v1 depth noise | 0.710 | 0.605 | 1.000 | 0.710 | – | 10.0 ms | 1.0 MB |",
            "its recall is 0.710 against the ERP's 0.710 (100.0 % of it: 480 phone frames, 480 ERP frames)",
            "| 360°: ERP fused directly | depth from colour (stereo) | 0.710 | 0.605 | 1.000 | 0.710 | 2000.0 ms | 10.0 ms | 1.0 MB |",
        ] {
            assert!(page.contains(part), "{part:?} is missing from:\n{page}");
        }
        assert!(!page.contains("{{"), "an unfilled placeholder");
        for plot in [
            "fscore-vs-frames-ground-truth",
            "operator-kinect-v1",
            "fscore-vs-frames-stereo",
        ] {
            assert!(options.plots.join(plot).with_extension("png").exists());
            assert!(page.contains(&format!("(doc/{plot}.png)")));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn fusion(frames: usize, draw: usize, fscore: f64) -> Fusion {
        Fusion {
            images: Images::FourViews,
            depth: Depth::GroundTruth,
            frames,
            draw,
            fused_images: frames * 4,
            fscore,
            precision: 1.0,
            recall: fscore,
            accuracy: 0.01,
            completeness: 0.02,
            integrate_seconds: 0.1,
            depth_seconds: None,
            megabytes: 1.0,
        }
    }

    #[test]
    fn the_page_names_the_ways_of_fusing_a_partial_run_fused() {
        assert_eq!(images_arg(&Images::ALL), "");
        let some = [
            Images::ErpDirect,
            Images::OperatorUnfiltered,
            Images::OperatorMasked,
        ];
        assert_eq!(images_arg(&some), " --images erp,operator");
    }

    #[test]
    fn a_row_with_an_empty_mesh_reads_back() {
        let mut r = fusion(5, 0, 0.0);
        (r.accuracy, r.completeness) = (f64::INFINITY, f64::INFINITY);
        let line = serde_json::to_string(&r).unwrap();
        assert!(line.contains("\"accuracy\":null"), "{line}");
        let back: Fusion = serde_json::from_str(&line).unwrap();
        assert_eq!(back, r);
    }

    #[test]
    fn curves_average_the_draws_and_frames_needed_is_the_first_within_five_percent() {
        let r = vec![
            fusion(5, 0, 0.5),
            fusion(5, 1, 0.7),
            fusion(20, 0, 0.93),
            fusion(20, 1, 0.95),
            fusion(100, 0, 0.99),
        ];
        let c = curve(&r, Images::FourViews, Depth::GroundTruth, |f| f.fscore);
        assert_eq!(c.len(), 3);
        assert!((c[0].1 - 0.6).abs() < 1e-12 && c[0].2 == 0.5 && c[0].3 == 0.7);
        // 0.94 ≥ 0.95 · 0.99 = 0.9405? No: 0.94 < 0.9405, so 100 frames.
        assert_eq!(frames_needed(&c), Some((100, 0.99)));
        let r2 = vec![fusion(5, 0, 0.96), fusion(100, 0, 0.99)];
        let c2 = curve(&r2, Images::FourViews, Depth::GroundTruth, |f| f.fscore);
        assert_eq!(frames_needed(&c2), Some((5, 0.99)));
        // A camera whose best mesh is no mesh has no frames needed.
        assert_eq!(
            frames_needed(&[(20.0, 0.0, 0.0, 0.0), (100.0, 0.05, 0.05, 0.05)]),
            None
        );
        assert!(curve(&r, Images::Phone, Depth::GroundTruth, |f| f.fscore).is_empty());
    }
}
