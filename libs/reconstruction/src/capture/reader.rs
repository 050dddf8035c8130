//! Reading posed RGB-D sequences in the folder layout `panofleet capture` writes
//! (docs/capture.md), which is ScanNet's / Atlas's: `color/%08d.jpg`, `depth/%08d.png`
//! (16-bit, millimetres, 0 = none), `pose/%08d.txt` (4×4 camera-to-world, OpenCV axes),
//! `intrinsics.txt` (3×3 K) or ScanNet's `intrinsic/intrinsic_depth.txt` (4×4); ERP
//! sequences (`erp/`, no intrinsics, depth = range) are recognised by their folder name or
//! an EQUIRECTANGULAR `transforms.json`. [`crate::sequence_fusion`] fuses a whole folder.
//!
//! Every error names the file (or folder) at fault.
//!
//! Over the usual size because of its tests (the last quarter: both layouts, resume, the errors).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{DMat4, DVec4};
use image::DynamicImage;
use serde::{Deserialize, Serialize};

use crate::depth::DepthError;
use crate::frame::{Frame, FrameError, Projection, validate_pose};
use crate::volume::VolumeError;
use panofleet_render::{CameraPose, PinholeIntrinsics};

/// Errors of reading and fusing sequences.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A folder the layout needs is missing.
    #[error("{}: folder not found; a sequence folder holds depth/ or color/ (or both), pose/ or trajectory.tum (and intrinsics.txt unless it is an ERP folder), as `panofleet capture` writes", path.display())]
    MissingFolder {
        /// The folder.
        path: PathBuf,
    },
    /// The depth folder holds no PNG.
    #[error("{}: no frames (no depth/*.png, and no color/*.jpg or *.png)", path.display())]
    NoFrames {
        /// The sequence folder.
        path: PathBuf,
    },
    /// A frame's pose file is missing.
    #[error("{}: pose file missing (every depth/N.png needs pose/N.txt)", path.display())]
    MissingPose {
        /// The pose file expected.
        path: PathBuf,
    },
    /// A frame's colour image is missing.
    #[error("{}: colour image missing (color/ exists, so every frame needs one)", path.display())]
    MissingColour {
        /// The colour file expected (.jpg).
        path: PathBuf,
    },
    /// A pose file does not hold a finite rigid 4×4 matrix.
    #[error("{}: {message}", path.display())]
    BadPose {
        /// The pose file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No intrinsics for a pinhole sequence.
    #[error("{}: no intrinsics.txt or intrinsic/intrinsic_depth.txt, and not an ERP sequence (folder `erp` or an EQUIRECTANGULAR transforms.json)", path.display())]
    MissingIntrinsics {
        /// The sequence folder.
        path: PathBuf,
    },
    /// An intrinsics file is malformed.
    #[error("{}: {message}", path.display())]
    BadIntrinsics {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An image cannot be read or decoded.
    #[error("{}: cannot read the image: {message}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A depth image is not 16-bit grey.
    #[error("{}: depth must be a 16-bit grey PNG in millimetres, this is {kind}", path.display())]
    DepthFormat {
        /// The depth file.
        path: PathBuf,
        /// What it is.
        kind: String,
    },
    /// A depth or label image has another size than the sequence's.
    #[error("{}: {got_w}×{got_h} pixels, the sequence's frames are {want_w}×{want_h}", path.display())]
    ImageSize {
        /// The image file.
        path: PathBuf,
        /// Its width.
        got_w: u32,
        /// Its height.
        got_h: u32,
        /// The sequence's width.
        want_w: u32,
        /// The sequence's height.
        want_h: u32,
    },
    /// A file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A frame was refused by the integrator.
    #[error("{}: {source}", path.display())]
    Frame {
        /// The frame's depth file.
        path: PathBuf,
        /// Why.
        #[source]
        source: FrameError,
    },
    /// The depth source failed.
    #[error("{}: {source}", path.display())]
    Depth {
        /// The frame's depth file.
        path: PathBuf,
        /// Why.
        #[source]
        source: DepthError,
    },
    /// Bad volume settings.
    #[error(transparent)]
    Volume(#[from] VolumeError),
    /// Bad fusion settings (the message names the field).
    #[error("{0}")]
    Settings(String),
}

/// How a sequence's pixels map to rays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ProjectionHint {
    /// Pinhole with intrinsics if an intrinsics file exists, ERP if the folder says so.
    #[default]
    Auto,
    /// Pinhole (intrinsics file required).
    Pinhole,
    /// Equirectangular (depth is the range along the ray).
    Equirectangular,
}

/// Reader settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReadOptions {
    /// Depth PNG units per metre (1000: millimetres).
    pub depth_scale: f32,
    /// Projection.
    pub projection: ProjectionHint,
    /// Read colour images (when `color/` exists).
    pub colour: bool,
    /// Read label images (when `labels/` exists).
    pub labels: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self {
            depth_scale: 1000.0,
            projection: ProjectionHint::Auto,
            colour: true,
            labels: true,
        }
    }
}

/// The files of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameFiles {
    /// File stem (`00000012`).
    pub stem: String,
    /// `depth/<stem>.png`, when the sequence has depth (a colour-only sequence is fused with
    /// depth from colour).
    pub depth: Option<PathBuf>,
    /// `pose/<stem>.txt`, or the sequence's `trajectory.tum` where its poses come from.
    pub pose: PathBuf,
    /// `color/<stem>.jpg` (or .png), when the sequence has colour.
    pub colour: Option<PathBuf>,
    /// `labels/<stem>.png`, when the sequence has labels.
    pub labels: Option<PathBuf>,
}

impl FrameFiles {
    /// The file that names the frame in messages: its depth image, else its colour image.
    pub fn main_file(&self) -> &Path {
        self.depth
            .as_deref()
            .or(self.colour.as_deref())
            .unwrap_or(&self.pose)
    }
}

/// An opened sequence: its projection and frame files (poses already checked).
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The sequence folder.
    pub root: PathBuf,
    /// Pixel ↔ ray mapping (size from the first depth image).
    pub projection: Projection,
    /// Frames, in file order.
    pub frames: Vec<FrameFiles>,
    /// Camera-to-world pose of each frame.
    pub poses: Vec<CameraPose>,
    /// For ScanNet-style sequences whose colour differs from the depth: colour K.
    colour_intrinsics: Option<PinholeIntrinsics>,
    options: ReadOptions,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Parses whitespace-separated numbers.
fn numbers(text: &str) -> Result<Vec<f64>, String> {
    text.split_whitespace()
        .map(|w| {
            w.parse::<f64>()
                .map_err(|_| format!("`{w}` is not a number"))
        })
        .collect()
}

/// A TUM trajectory file: `(timestamp, camera-to-world pose)` a line, in file order
/// (`timestamp tx ty tz qx qy qz qw`; `#` starts a comment). Errors name the file and line.
pub fn read_tum(path: &Path) -> Result<Vec<(f64, CameraPose)>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, message: String| DatasetError::BadPose {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let mut stamped: Vec<(f64, CameraPose)> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| {
                bad(
                    i + 1,
                    format!("not a number ({e}); a TUM line is `timestamp tx ty tz qx qy qz qw`"),
                )
            })?;
        stamped.push(tum_pose(&v).map_err(|e| bad(i + 1, e))?);
    }
    Ok(stamped)
}

/// One TUM pose from its eight numbers `timestamp tx ty tz qx qy qz qw` (checked: finite, a
/// unit quaternion within 1e-3, a valid pose).
pub fn tum_pose(v: &[f64]) -> Result<(f64, CameraPose), String> {
    if v.len() != 8 {
        return Err(format!(
            "{} numbers; a TUM line is `timestamp tx ty tz qx qy qz qw` (8)",
            v.len()
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err("a NaN or infinite value".into());
    }
    let q = glam::DQuat::from_xyzw(v[4], v[5], v[6], v[7]);
    if (q.length() - 1.0).abs() > 1e-3 {
        return Err(format!(
            "the quaternion (qx qy qz qw) has length {:.4}, not 1",
            q.length()
        ));
    }
    let m =
        glam::DMat4::from_rotation_translation(q.normalize(), glam::DVec3::new(v[1], v[2], v[3]));
    let pose = CameraPose { camera_to_world: m };
    validate_pose(&pose).map_err(|e| e.to_string())?;
    Ok((v[0], pose))
}

/// The poses of the frames `stems` of sequence `dir` from its TUM trajectory `path`
/// (`timestamp tx ty tz qx qy qz qw` a line, camera-to-world, OpenCV camera axes; `#` starts a
/// comment). With the sequence's `frames.csv` (columns `index` and `time_ns`, as `panofleet
/// capture` writes) each frame takes the pose stamped within 1 ms of its time; without it the
/// trajectory must hold one pose per frame, in frame order.
pub fn tum_poses(
    path: &Path,
    dir: &Path,
    stems: &[String],
) -> Result<Vec<CameraPose>, DatasetError> {
    let stamped = read_tum(path)?;
    let times = frame_times(dir)?;
    match times {
        None if stamped.len() == stems.len() => Ok(stamped.into_iter().map(|(_, p)| p).collect()),
        None => Err(DatasetError::BadPose {
            path: path.to_path_buf(),
            message: format!(
                "{} poses for {} frames; give one pose per frame in frame order, or a frames.csv (index,time_ns) beside it to match poses to frames by time",
                stamped.len(),
                stems.len()
            ),
        }),
        Some(times) => stems
            .iter()
            .map(|stem| {
                let t = times.get(stem).copied().ok_or_else(|| DatasetError::BadPose {
                    path: dir.join("frames.csv"),
                    message: format!("frame {stem} has no row (index,time_ns)"),
                })?;
                stamped
                    .iter()
                    .filter(|(s, _)| (s - t).abs() <= 1e-3)
                    .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
                    .map(|(_, p)| *p)
                    .ok_or_else(|| DatasetError::BadPose {
                        path: path.to_path_buf(),
                        message: format!(
                            "no pose within 1 ms of frame {stem} (t = {t:.6} s); remove the frames the trajectory lacks"
                        ),
                    })
            })
            .collect(),
    }
}

/// Frame times (seconds) by frame stem from `dir/frames.csv`, when it exists.
fn frame_times(dir: &Path) -> Result<Option<BTreeMap<String, f64>>, DatasetError> {
    let path = dir.join("frames.csv");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    let column = |name: &str| header.iter().position(|h| *h == name);
    let (Some(index), Some(time)) = (column("index"), column("time_ns")) else {
        return Err(DatasetError::BadPose {
            path,
            message: "the header needs the columns `index` and `time_ns`".into(),
        });
    };
    let mut out = BTreeMap::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let (Some(stem), Some(ns)) = (cells.get(index), cells.get(time)) else {
            return Err(DatasetError::BadPose {
                path: path.clone(),
                message: format!("line {}: too few columns", i + 2),
            });
        };
        let ns: u64 = ns.parse().map_err(|_| DatasetError::BadPose {
            path: path.clone(),
            message: format!(
                "line {}: time_ns {ns:?} is not a whole number of nanoseconds",
                i + 2
            ),
        })?;
        out.insert(stem.to_string(), ns as f64 * 1e-9);
    }
    Ok(Some(out))
}

/// Reads a 4×4 camera-to-world pose file (rows of four numbers).
pub fn read_pose(path: &Path) -> Result<CameraPose, DatasetError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DatasetError::MissingPose {
                path: path.to_path_buf(),
            });
        }
        Err(e) => return Err(io_err(path)(e)),
    };
    let bad = |message: String| DatasetError::BadPose {
        path: path.to_path_buf(),
        message,
    };
    let v = numbers(&text).map_err(|m| bad(format!("not a 4×4 matrix: {m}")))?;
    if v.len() != 16 {
        return Err(bad(format!("{} numbers, a 4×4 pose needs 16", v.len())));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(bad(
            "the pose has NaN or infinite entries (an invalid frame; remove it from the sequence)"
                .into(),
        ));
    }
    let row = |r: usize| DVec4::new(v[r * 4], v[r * 4 + 1], v[r * 4 + 2], v[r * 4 + 3]);
    let pose = CameraPose {
        camera_to_world: DMat4::from_cols(row(0), row(1), row(2), row(3)).transpose(),
    };
    validate_pose(&pose).map_err(|e| bad(e.to_string()))?;
    Ok(pose)
}

/// Reads a 3×3 (or 4×4, ScanNet) intrinsics file for images of `width × height` pixels.
pub fn read_intrinsics(
    path: &Path,
    width: u32,
    height: u32,
) -> Result<PinholeIntrinsics, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |message: String| DatasetError::BadIntrinsics {
        path: path.to_path_buf(),
        message,
    };
    let v = numbers(&text).map_err(&bad)?;
    let (fx, cx, fy, cy) = match v.len() {
        9 => (v[0], v[2], v[4], v[5]),
        16 => (v[0], v[2], v[5], v[6]),
        n => return Err(bad(format!("{n} numbers, a 3×3 or 4×4 K needs 9 or 16"))),
    };
    if !([fx, fy].iter().all(|f| *f > 0.0 && f.is_finite()) && cx.is_finite() && cy.is_finite()) {
        return Err(bad(format!(
            "fx {fx} fy {fy} cx {cx} cy {cy}: focal lengths must be positive and finite"
        )));
    }
    Ok(PinholeIntrinsics {
        fx,
        fy,
        cx,
        cy,
        width,
        height,
    })
}

fn decode(path: &Path) -> Result<DynamicImage, DatasetError> {
    image::ImageReader::open(path)
        .map_err(io_err(path))?
        .with_guessed_format()
        .map_err(io_err(path))?
        .decode()
        .map_err(|e| DatasetError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Reads a 16-bit depth PNG as metres (0 = none).
pub fn read_depth(path: &Path, depth_scale: f32) -> Result<(u32, u32, Vec<f32>), DatasetError> {
    match decode(path)? {
        DynamicImage::ImageLuma16(img) => {
            let (w, h) = img.dimensions();
            let inv = 1.0 / depth_scale;
            Ok((
                w,
                h,
                img.into_raw().into_iter().map(|v| v as f32 * inv).collect(),
            ))
        }
        other => Err(DatasetError::DepthFormat {
            path: path.to_path_buf(),
            kind: format!("{:?}", other.color()),
        }),
    }
}

fn image_size_error(path: &Path, got: (u32, u32), want: (u32, u32)) -> DatasetError {
    DatasetError::ImageSize {
        path: path.to_path_buf(),
        got_w: got.0,
        got_h: got.1,
        want_w: want.0,
        want_h: want.1,
    }
}

impl Sequence {
    /// Opens the sequence in `dir`: lists the frames, reads and checks every pose, finds the
    /// projection.
    pub fn open(dir: &Path, options: ReadOptions) -> Result<Self, DatasetError> {
        if !dir.is_dir() {
            return Err(DatasetError::MissingFolder {
                path: dir.to_path_buf(),
            });
        }
        let depth_dir = dir.join("depth");
        let pose_dir = dir.join("pose");
        let colour_dir = dir.join("color");
        let tum = dir.join("trajectory.tum");
        let has_depth = depth_dir.is_dir();
        if !has_depth && !colour_dir.is_dir() {
            return Err(DatasetError::MissingFolder { path: depth_dir });
        }
        if !pose_dir.is_dir() && !tum.is_file() {
            return Err(DatasetError::MissingFolder { path: pose_dir });
        }
        // Frames are the depth images, or the colour images of a colour-only sequence.
        let (list_dir, extensions): (&Path, &[&str]) = if has_depth {
            (&depth_dir, &["png"])
        } else {
            (&colour_dir, &["jpg", "png"])
        };
        let mut stems: Vec<String> = std::fs::read_dir(list_dir)
            .map_err(io_err(list_dir))?
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let p = e.path();
                let ext = p.extension().and_then(|x| x.to_str())?;
                extensions
                    .contains(&ext)
                    .then(|| p.file_stem()?.to_str().map(str::to_owned))
                    .flatten()
            })
            .filter(|s| !s.starts_with('.'))
            .collect();
        if stems.is_empty() {
            return Err(DatasetError::NoFrames {
                path: dir.to_path_buf(),
            });
        }
        // Numeric order when every stem is a number (ScanNet writes 0.png … 10.png).
        if stems.iter().all(|s| s.parse::<u64>().is_ok()) {
            stems.sort_by_key(|s| s.parse::<u64>().unwrap_or(0));
        } else {
            stems.sort();
        }
        // A colour-only frame written as both .jpg and .png is one frame.
        stems.dedup();
        let has_colour = (options.colour || !has_depth) && colour_dir.is_dir();
        let labels_dir = dir.join("labels");
        let has_labels = options.labels && labels_dir.is_dir();
        // Poses: one file per frame, or a TUM trajectory matched to the frames.
        let from_tum = (!pose_dir.is_dir())
            .then(|| tum_poses(&tum, dir, &stems))
            .transpose()?;
        let mut frames = Vec::with_capacity(stems.len());
        let mut poses = Vec::with_capacity(stems.len());
        for (i, stem) in stems.into_iter().enumerate() {
            let pose = match &from_tum {
                Some(tum_poses) => {
                    poses.push(tum_poses[i]);
                    tum.clone()
                }
                None => {
                    let pose = pose_dir.join(format!("{stem}.txt"));
                    poses.push(read_pose(&pose)?);
                    pose
                }
            };
            let colour = if has_colour {
                let jpg = colour_dir.join(format!("{stem}.jpg"));
                let png = colour_dir.join(format!("{stem}.png"));
                Some(if jpg.is_file() {
                    jpg
                } else if png.is_file() {
                    png
                } else {
                    return Err(DatasetError::MissingColour { path: jpg });
                })
            } else {
                None
            };
            let labels = has_labels
                .then(|| labels_dir.join(format!("{stem}.png")))
                .filter(|p| p.is_file());
            frames.push(FrameFiles {
                depth: has_depth.then(|| depth_dir.join(format!("{stem}.png"))),
                stem,
                pose,
                colour,
                labels,
            });
        }
        let first = frames[0].main_file().to_path_buf();
        let (w, h) = image::image_dimensions(&first).map_err(|e| DatasetError::Image {
            path: first.clone(),
            message: e.to_string(),
        })?;
        let k3 = dir.join("intrinsics.txt");
        let k4 = dir.join("intrinsic").join("intrinsic_depth.txt");
        let k_file = [k3, k4].into_iter().find(|p| p.is_file());
        let erp_named = dir.file_name().and_then(|n| n.to_str()) == Some("erp")
            || std::fs::read_to_string(dir.join("transforms.json"))
                .is_ok_and(|t| t.contains("EQUIRECTANGULAR"));
        let use_erp = match options.projection {
            ProjectionHint::Equirectangular => true,
            ProjectionHint::Pinhole => false,
            ProjectionHint::Auto => k_file.is_none() && erp_named,
        };
        let mut colour_intrinsics = None;
        let projection = if use_erp {
            Projection::Equirectangular {
                width: w,
                height: h,
            }
        } else {
            let Some(k_file) = k_file else {
                return Err(DatasetError::MissingIntrinsics {
                    path: dir.to_path_buf(),
                });
            };
            let kc = dir.join("intrinsic").join("intrinsic_color.txt");
            if kc.is_file() && k_file.ends_with("intrinsic_depth.txt") {
                colour_intrinsics = Some(read_intrinsics(&kc, 0, 0)?);
            }
            Projection::Pinhole(read_intrinsics(&k_file, w, h)?)
        };
        Ok(Self {
            root: dir.to_path_buf(),
            projection,
            frames,
            poses,
            colour_intrinsics,
            options,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there is no frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Whether the frames have depth images (else only colour: fuse them with depth from
    /// colour).
    pub fn has_depth(&self) -> bool {
        self.frames.first().is_some_and(|f| f.depth.is_some())
    }

    /// Reads frame `i`'s images (a colour-only frame has an empty depth).
    pub fn read_frame(&self, i: usize) -> Result<Frame, DatasetError> {
        let files = &self.frames[i];
        let want = (self.projection.width(), self.projection.height());
        let depth = match &files.depth {
            Some(path) => {
                let (w, h, depth) = read_depth(path, self.options.depth_scale)?;
                if (w, h) != want {
                    return Err(image_size_error(path, (w, h), want));
                }
                depth
            }
            None => Vec::new(),
        };
        let colour = match &files.colour {
            Some(p) => Some(self.colour_for_depth(p, want)?),
            None => None,
        };
        let labels = match &files.labels {
            Some(p) => {
                let img = decode(p)?.into_luma8();
                if img.dimensions() != want {
                    return Err(image_size_error(p, img.dimensions(), want));
                }
                Some(img.into_raw())
            }
            None => None,
        };
        Ok(Frame {
            projection: self.projection,
            pose: self.poses[i],
            depth,
            colour,
            labels,
        })
    }

    /// The colour image resampled (nearest) onto the depth pixels when sizes differ.
    fn colour_for_depth(&self, path: &Path, want: (u32, u32)) -> Result<Vec<u8>, DatasetError> {
        let img = decode(path)?.into_rgb8();
        let (cw, ch) = img.dimensions();
        if (cw, ch) == want {
            return Ok(img.into_raw());
        }
        let (w, h) = (want.0 as usize, want.1 as usize);
        let mut out = vec![0u8; w * h * 3];
        let kd = match self.projection {
            Projection::Pinhole(k) => Some(k),
            Projection::Equirectangular { .. } => None,
        };
        for r in 0..h {
            for c in 0..w {
                let (x, y) = match (kd, self.colour_intrinsics) {
                    (Some(kd), Some(kc)) => (
                        (c as f64 - kd.cx) / kd.fx * kc.fx + kc.cx,
                        (r as f64 - kd.cy) / kd.fy * kc.fy + kc.cy,
                    ),
                    _ => (
                        (c as f64 + 0.5) * cw as f64 / w as f64 - 0.5,
                        (r as f64 + 0.5) * ch as f64 / h as f64 - 0.5,
                    ),
                };
                let (x, y) = (x.round(), y.round());
                if x >= 0.0 && y >= 0.0 && x < cw as f64 && y < ch as f64 {
                    let p = img.get_pixel(x as u32, y as u32).0;
                    out[(r * w + c) * 3..(r * w + c) * 3 + 3].copy_from_slice(&p);
                }
            }
        }
        Ok(out)
    }
}

/// The sequence folders under a capture folder (`<camera>/erp`, `<camera>/views`,
/// `<camera>/views/<name>`, `<camera>`), or `dir` itself when it is one; sorted.
pub fn find_sequences(dir: &Path) -> Vec<PathBuf> {
    fn is_sequence(p: &Path) -> bool {
        (p.join("depth").is_dir() || p.join("color").is_dir())
            && (p.join("pose").is_dir() || p.join("trajectory.tum").is_file())
    }
    fn walk(p: &Path, depth: usize, out: &mut Vec<PathBuf>) {
        if is_sequence(p) {
            out.push(p.to_path_buf());
            return;
        }
        if depth == 0 {
            return;
        }
        if let Ok(rd) = std::fs::read_dir(p) {
            let mut subs: Vec<PathBuf> = rd
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect();
            subs.sort();
            for s in subs {
                walk(&s, depth - 1, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, 3, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sequence_fusion::{FuseOptions, fuse_sequence};
    use image::{ImageBuffer, Luma, Rgb};
    use panofleet_engine::resources::Parallelism;

    struct TempDir(PathBuf);
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A 2-frame pinhole sequence of a wall 2 m ahead.
    fn write_sequence(name: &str) -> TempDir {
        let root = std::env::temp_dir().join(format!("panofleet-ds-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        for d in ["depth", "pose", "color"] {
            std::fs::create_dir_all(root.join(d)).unwrap();
        }
        let k = PinholeIntrinsics::from_fov(16, 12, 1.0, 0.8);
        std::fs::write(
            root.join("intrinsics.txt"),
            format!("{} 0 {}\n0 {} {}\n0 0 1\n", k.fx, k.cx, k.fy, k.cy),
        )
        .unwrap();
        for i in 0..2 {
            let stem = format!("{i:08}");
            let depth: ImageBuffer<Luma<u16>, Vec<u16>> =
                ImageBuffer::from_pixel(16, 12, Luma([2000]));
            depth
                .save(root.join("depth").join(format!("{stem}.png")))
                .unwrap();
            let colour: ImageBuffer<Rgb<u8>, Vec<u8>> =
                ImageBuffer::from_pixel(16, 12, Rgb([90, 120, 200]));
            colour
                .save(root.join("color").join(format!("{stem}.jpg")))
                .unwrap();
            // Looking along +x (OpenCV axes: z = world x, x = −world y, y = −world z).
            std::fs::write(
                root.join("pose").join(format!("{stem}.txt")),
                "0 0 1 0\n-1 0 0 0\n0 -1 0 1.2\n0 0 0 1\n",
            )
            .unwrap();
        }
        TempDir(root)
    }

    #[test]
    fn a_sequence_fuses_with_progress() {
        let dir = write_sequence("ok");
        let seq = Sequence::open(&dir.0, ReadOptions::default()).unwrap();
        assert_eq!(seq.len(), 2);
        assert!(matches!(seq.projection, Projection::Pinhole(k) if k.width == 16));
        let f = seq.read_frame(1).unwrap();
        assert!((f.depth[5] - 2.0).abs() < 1e-6);
        let mut calls = Vec::new();
        let (vol, report) = fuse_sequence(
            &dir.0,
            &FuseOptions::default(),
            &Parallelism::serial(),
            &mut |d, t| calls.push((d, t)),
        )
        .unwrap();
        assert_eq!(calls, vec![(1, 2), (2, 2)]);
        assert_eq!(report.frames, 2);
        assert!(vol.block_count() > 0);
    }

    #[test]
    fn scannet_layout_with_larger_colour_images() {
        let dir = write_sequence("scannet");
        std::fs::remove_file(dir.0.join("intrinsics.txt")).unwrap();
        std::fs::create_dir_all(dir.0.join("intrinsic")).unwrap();
        let k = PinholeIntrinsics::from_fov(16, 12, 1.0, 0.8);
        let four = |k: &PinholeIntrinsics| {
            format!(
                "{} 0 {} 0\n0 {} {} 0\n0 0 1 0\n0 0 0 1\n",
                k.fx, k.cx, k.fy, k.cy
            )
        };
        std::fs::write(dir.0.join("intrinsic/intrinsic_depth.txt"), four(&k)).unwrap();
        let kc = PinholeIntrinsics::from_fov(32, 24, 1.0, 0.8);
        std::fs::write(dir.0.join("intrinsic/intrinsic_color.txt"), four(&kc)).unwrap();
        // Colour twice the depth's size, left half red, right half blue.
        let colour: ImageBuffer<Rgb<u8>, Vec<u8>> = ImageBuffer::from_fn(32, 24, |x, _| {
            if x < 16 {
                Rgb([250, 0, 0])
            } else {
                Rgb([0, 0, 250])
            }
        });
        colour.save(dir.0.join("color/00000000.png")).unwrap();
        std::fs::remove_file(dir.0.join("color/00000000.jpg")).unwrap();
        let seq = Sequence::open(&dir.0, ReadOptions::default()).unwrap();
        let f = seq.read_frame(0).unwrap();
        let c = f.colour.unwrap();
        assert_eq!(c.len(), 16 * 12 * 3);
        assert!(c[0] > 200 && c[2] < 50, "left is red");
        assert!(c[15 * 3 + 2] > 200, "right is blue");
    }

    #[test]
    fn a_capture_folder_lists_its_sequences_and_fuses_them_together() {
        let root = write_sequence("capture-root");
        // Move the sequence into <camera>/views and copy it to <camera2>.
        let cam = root.0.join("phone");
        std::fs::create_dir_all(&cam).unwrap();
        for d in ["depth", "pose", "color", "intrinsics.txt"] {
            std::fs::rename(root.0.join(d), cam.join(d)).unwrap();
        }
        std::fs::create_dir_all(root.0.join("ground_truth")).unwrap();
        let found = find_sequences(&root.0);
        assert_eq!(found, vec![cam.clone()]);
        let (vol, report) = fuse_sequence(
            &root.0,
            &FuseOptions::default(),
            &Parallelism::serial(),
            &mut |_, _| {},
        )
        .unwrap();
        assert_eq!(report.frames, 2);
        assert!(!vol.is_empty());
        let empty = root.0.join("ground_truth");
        assert!(matches!(
            fuse_sequence(
                &empty,
                &FuseOptions::default(),
                &Parallelism::serial(),
                &mut |_, _| {}
            ),
            Err(DatasetError::MissingFolder { .. })
        ));
    }

    #[test]
    fn errors_name_the_file() {
        let dir = write_sequence("missing-pose");
        std::fs::remove_file(dir.0.join("pose/00000001.txt")).unwrap();
        let e = Sequence::open(&dir.0, ReadOptions::default()).unwrap_err();
        assert!(matches!(e, DatasetError::MissingPose { .. }));
        assert!(e.to_string().contains("pose/00000001.txt"), "{e}");

        let dir = write_sequence("nan-pose");
        std::fs::write(
            dir.0.join("pose/00000000.txt"),
            "nan 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        )
        .unwrap();
        let e = Sequence::open(&dir.0, ReadOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("pose/00000000.txt") && e.to_string().contains("NaN"),
            "{e}"
        );
        std::fs::write(
            dir.0.join("pose/00000000.txt"),
            "-inf -inf -inf -inf\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        )
        .unwrap();
        assert!(matches!(
            Sequence::open(&dir.0, ReadOptions::default()),
            Err(DatasetError::BadPose { .. })
        ));

        let dir = write_sequence("size");
        let small: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_pixel(8, 12, Luma([2000]));
        small.save(dir.0.join("depth/00000001.png")).unwrap();
        let seq = Sequence::open(&dir.0, ReadOptions::default()).unwrap();
        let e = seq.read_frame(1).unwrap_err();
        assert!(matches!(
            e,
            DatasetError::ImageSize {
                got_w: 8,
                want_w: 16,
                ..
            }
        ));
        assert!(e.to_string().contains("depth/00000001.png"), "{e}");

        let dir = write_sequence("unreadable");
        std::fs::write(dir.0.join("depth/00000000.png"), b"not a png").unwrap();
        let e = Sequence::open(&dir.0, ReadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("depth/00000000.png"), "{e}");
        std::fs::remove_file(dir.0.join("intrinsics.txt")).unwrap();

        let e = Sequence::open(&dir.0.join("nope"), ReadOptions::default()).unwrap_err();
        assert!(matches!(e, DatasetError::MissingFolder { .. }) && e.to_string().contains("nope"));
        let dir = write_sequence("no-k");
        std::fs::remove_file(dir.0.join("intrinsics.txt")).unwrap();
        let e = Sequence::open(&dir.0, ReadOptions::default()).unwrap_err();
        assert!(matches!(e, DatasetError::MissingIntrinsics { .. }), "{e}");
    }
}
