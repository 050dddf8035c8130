//! Writing captures in the layouts reconstruction tools read: one ScanNet/Atlas-style
//! folder per sequence (`color/%08d.jpg`, `depth/%08d.png` in millimetres, `labels/%08d.png`,
//! `pose/%08d.txt` camera-to-world, `intrinsics.txt`), with a nerfstudio `transforms.json`,
//! a TUM trajectory and a frame index beside them, and a stella_vslam equirectangular
//! config for ERP sequences. Every file is written atomically; a frame's pose file is
//! written last, so its presence marks the frame complete (resume).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageBuffer, ImageEncoder, Luma};
use panofleet_engine::io::write_atomic;
use panofleet_engine::resources::Parallelism;
use panofleet_render::{PinholeIntrinsics, RenderedImage};

use super::captured::{CapturedFrame, FrameKind};
use super::formats::{self, FrameRecord, file_stem};

/// Depths at or beyond this many metres are written as 0 (no measurement) in 16-bit PNGs.
pub const MAX_DEPTH_MM: f32 = 65_535.0;

/// Errors of writing a capture.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A file could not be written.
    #[error("{}: cannot write: {source}; check free space and permissions", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// What to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteOptions {
    /// ERP frames of 360° cameras.
    pub erp: bool,
    /// Perspective views of 360° cameras (and pinhole cameras' frames).
    pub views: bool,
    /// Label images.
    pub labels: bool,
    /// JPEG quality of colour images, 1–100.
    pub jpeg_quality: u8,
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self {
            erp: true,
            views: true,
            labels: true,
            jpeg_quality: 95,
        }
    }
}

/// What the writer knows about a camera beyond its frames.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    /// Name.
    pub name: String,
    /// Nominal frame rate for video-oriented tools, frames per second.
    pub fps: f64,
    /// First ERP row showing the carrier's own body, when it is visible.
    pub body_row: Option<u32>,
}

/// The kind of a sequence folder.
#[derive(Clone, Debug, PartialEq)]
pub enum SequenceKind {
    /// ERP frames.
    Erp {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// Pinhole frames (intrinsics may differ per frame only when views differ).
    Pinhole,
}

/// One output folder and the frames written to it.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// Folder relative to the output root.
    pub rel: String,
    /// Camera id.
    pub camera: u32,
    /// ERP or pinhole.
    pub kind: SequenceKind,
    /// Frames in index order.
    pub frames: Vec<FrameRecord>,
}

/// Writes frames of any number of cameras under one root folder.
pub struct CaptureWriter {
    root: PathBuf,
    options: WriteOptions,
    cameras: BTreeMap<u32, CameraInfo>,
    sequences: BTreeMap<String, Sequence>,
    /// Frames whose image files were written.
    pub written: u64,
    /// Frames recorded without images (already on disk).
    pub skipped: u64,
}

/// One file to encode.
enum Job<'a> {
    Color(&'a RenderedImage),
    Depth(&'a RenderedImage),
    Labels(&'a RenderedImage),
}

/// Where a frame's files go: (sequence folder, index, record, image).
type Placement<'a> = (String, SequenceKind, FrameRecord, Option<&'a RenderedImage>);

impl CaptureWriter {
    /// A writer under `root`.
    pub fn new(root: &Path, options: WriteOptions) -> Self {
        Self {
            root: root.to_path_buf(),
            options,
            cameras: BTreeMap::new(),
            sequences: BTreeMap::new(),
            written: 0,
            skipped: 0,
        }
    }

    /// Registers a camera (name, rate, carrier mask) before its frames arrive.
    pub fn register_camera(&mut self, id: u32, info: CameraInfo) {
        self.cameras.insert(id, info);
    }

    /// The output root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The sequences written so far.
    pub fn sequences(&self) -> impl Iterator<Item = &Sequence> {
        self.sequences.values()
    }

    fn placements<'a>(&self, f: &'a CapturedFrame) -> Vec<Placement<'a>> {
        let name = &f.camera_name;
        let rec = |index: u32, view: Option<&str>, pose, intrinsics| FrameRecord {
            index,
            source_frame: f.frame,
            view: view.map(str::to_string),
            time_ns: f.time_ns,
            tick: f.tick,
            agent: f.agent,
            pose,
            intrinsics,
        };
        let mut out = Vec::new();
        match &f.kind {
            FrameKind::Erp { width, height } => {
                if self.options.erp {
                    out.push((
                        format!("{name}/erp"),
                        SequenceKind::Erp {
                            width: *width,
                            height: *height,
                        },
                        rec(f.frame, None, f.pose, None),
                        f.image.as_ref(),
                    ));
                }
                if self.options.views && !f.views.is_empty() {
                    let same = f
                        .views
                        .iter()
                        .all(|v| v.intrinsics == f.views[0].intrinsics);
                    let n = f.views.len() as u32;
                    for (j, v) in f.views.iter().enumerate() {
                        let (rel, index) = if same {
                            (format!("{name}/views"), f.frame * n + j as u32)
                        } else {
                            (format!("{name}/views/{}", v.name), f.frame)
                        };
                        out.push((
                            rel,
                            SequenceKind::Pinhole,
                            rec(index, Some(&v.name), v.pose, Some(v.intrinsics)),
                            v.image.as_ref(),
                        ));
                    }
                }
            }
            FrameKind::Pinhole(k) => {
                if self.options.views {
                    out.push((
                        name.clone(),
                        SequenceKind::Pinhole,
                        rec(f.frame, None, f.pose, Some(*k)),
                        f.image.as_ref(),
                    ));
                }
            }
        }
        out
    }

    /// Whether every file of `frame` is on disk already (its pose files exist).
    pub fn frame_on_disk(&self, frame: &CapturedFrame) -> bool {
        self.placements(frame).iter().all(|(rel, _, r, _)| {
            self.root
                .join(rel)
                .join("pose")
                .join(format!("{}.txt", file_stem(r.index)))
                .exists()
        })
    }

    /// The pose files a camera's frame `k` produces, given the frame's shape (for resume
    /// checks before the frame is captured again).
    pub fn pose_paths(&self, frame: &CapturedFrame) -> Vec<PathBuf> {
        self.placements(frame)
            .iter()
            .map(|(rel, _, r, _)| {
                self.root
                    .join(rel)
                    .join("pose")
                    .join(format!("{}.txt", file_stem(r.index)))
            })
            .collect()
    }

    /// Every file a frame's images and poses go to (colour, depth, labels when written, pose
    /// last), as [`Self::write`] writes them.
    pub fn frame_files(&self, frame: &CapturedFrame) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for (rel, _, r, _) in self.placements(frame) {
            let dir = self.root.join(rel);
            let stem = file_stem(r.index);
            out.push(dir.join("color").join(format!("{stem}.jpg")));
            out.push(dir.join("depth").join(format!("{stem}.png")));
            if self.options.labels {
                out.push(dir.join("labels").join(format!("{stem}.png")));
            }
            out.push(dir.join("pose").join(format!("{stem}.txt")));
        }
        out
    }

    /// Writes a frame's files (when it carries images) and records it.
    pub fn write(
        &mut self,
        frame: &CapturedFrame,
        parallelism: &Parallelism,
    ) -> Result<(), ExportError> {
        let placements = self.placements(frame);
        if placements.is_empty() {
            return Ok(()); // nothing of this frame is written with these options
        }
        let has_images = placements.iter().all(|p| p.3.is_some());
        if has_images {
            let mut jobs: Vec<(PathBuf, Job)> = Vec::new();
            for (rel, _, r, img) in &placements {
                let img = img.expect("checked");
                let dir = self.root.join(rel);
                let stem = file_stem(r.index);
                jobs.push((
                    dir.join("color").join(format!("{stem}.jpg")),
                    Job::Color(img),
                ));
                jobs.push((
                    dir.join("depth").join(format!("{stem}.png")),
                    Job::Depth(img),
                ));
                if self.options.labels {
                    jobs.push((
                        dir.join("labels").join(format!("{stem}.png")),
                        Job::Labels(img),
                    ));
                }
            }
            let quality = self.options.jpeg_quality.clamp(1, 100);
            let results: Vec<Result<(), ExportError>> = parallelism.install(|| {
                use rayon::prelude::*;
                jobs.par_iter()
                    .map(|(path, job)| encode(path, job, quality))
                    .collect()
            });
            results.into_iter().collect::<Result<(), _>>()?;
            // Pose files last: their presence marks the frame complete.
            for (rel, _, r, _) in &placements {
                let path = self
                    .root
                    .join(rel)
                    .join("pose")
                    .join(format!("{}.txt", file_stem(r.index)));
                write_text(&path, &formats::pose_text(&r.pose))?;
            }
            self.written += 1;
        } else {
            self.skipped += 1;
        }
        for (rel, kind, r, _) in placements {
            let seq = self
                .sequences
                .entry(rel.clone())
                .or_insert_with(|| Sequence {
                    rel,
                    camera: frame.camera,
                    kind,
                    frames: Vec::new(),
                });
            seq.frames.push(r);
        }
        Ok(())
    }

    /// Writes every sequence's index, trajectory, transforms and camera files; returns the
    /// files written.
    pub fn finish(&self) -> Result<Vec<PathBuf>, ExportError> {
        let mut written = Vec::new();
        for seq in self.sequences.values() {
            let dir = self.root.join(&seq.rel);
            let mut frames = seq.frames.clone();
            frames.sort_by_key(|f| f.index);
            let mut put = |name: &str, text: String| -> Result<(), ExportError> {
                let p = dir.join(name);
                write_text(&p, &text)?;
                written.push(p);
                Ok(())
            };
            put("frames.csv", formats::frames_csv(&frames))?;
            put("trajectory.tum", formats::tum(&frames))?;
            match seq.kind {
                SequenceKind::Erp { width, height } => {
                    put(
                        "transforms.json",
                        formats::nerfstudio_equirectangular(&frames, width, height),
                    )?;
                    let info = self.cameras.get(&seq.camera);
                    put(
                        "stella_vslam.yaml",
                        formats::stella_vslam_config(
                            info.map_or("camera", |i| i.name.as_str()),
                            width,
                            height,
                            info.map_or(1.0, |i| i.fps),
                            info.and_then(|i| i.body_row),
                        ),
                    )?;
                }
                SequenceKind::Pinhole => {
                    put(
                        "transforms.json",
                        formats::nerfstudio_pinhole(&frames, true),
                    )?;
                    let ks: Vec<PinholeIntrinsics> =
                        frames.iter().filter_map(|f| f.intrinsics).collect();
                    if let Some(k) = ks.first().filter(|k| ks.iter().all(|o| o == *k)) {
                        put("intrinsics.txt", formats::intrinsics_3x3(k))?;
                        put("intrinsic/intrinsic_color.txt", formats::intrinsics_4x4(k))?;
                        put("intrinsic/intrinsic_depth.txt", formats::intrinsics_4x4(k))?;
                    }
                }
            }
        }
        Ok(written)
    }
}

/// Writes text atomically.
pub fn write_text(path: &Path, text: &str) -> Result<(), ExportError> {
    write_atomic(path, |w| w.write_all(text.as_bytes())).map_err(|source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn encode(path: &Path, job: &Job, quality: u8) -> Result<(), ExportError> {
    let result = write_atomic(path, |w| {
        let to_io = |e: image::ImageError| std::io::Error::other(e);
        match job {
            Job::Color(img) => JpegEncoder::new_with_quality(w, quality)
                .write_image(&img.rgb, img.width, img.height, ExtendedColorType::Rgb8)
                .map_err(to_io),
            Job::Depth(img) => encode_depth(w, img.width, img.height, &img.depth),
            Job::Labels(img) => {
                PngEncoder::new_with_quality(w, CompressionType::Fast, FilterType::Sub)
                    .write_image(&img.labels, img.width, img.height, ExtendedColorType::L8)
                    .map_err(to_io)
            }
        }
    });
    result.map_err(|source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A depth image (metres, row-major) as a 16-bit millimetre PNG into `w`.
fn encode_depth(
    w: &mut dyn std::io::Write,
    width: u32,
    height: u32,
    depth: &[f32],
) -> std::io::Result<()> {
    let mm: Vec<u16> = depth.iter().map(|&d| depth_to_mm(d)).collect();
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(width, height, mm).expect("size");
    buf.write_with_encoder(PngEncoder::new_with_quality(
        w,
        CompressionType::Fast,
        FilterType::Sub,
    ))
    .map_err(std::io::Error::other)
}

/// Writes a depth image (metres; 0 = none) as a 16-bit millimetre PNG, as captures store
/// depth (atomically: a temporary file renamed).
pub fn write_depth_png(
    path: &Path,
    width: u32,
    height: u32,
    depth: &[f32],
) -> Result<(), ExportError> {
    write_atomic(path, |w| encode_depth(w, width, height, depth)).map_err(|source| {
        ExportError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// Depth in metres → 16-bit millimetres (0 = no measurement: not finite, ≤ 0 or beyond
/// 65.535 m).
pub fn depth_to_mm(d: f32) -> u16 {
    let mm = (d * 1000.0).round();
    if mm.is_finite() && mm > 0.0 && mm <= MAX_DEPTH_MM {
        mm as u16
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_mm_rounds_and_marks_out_of_range_as_zero() {
        assert_eq!(depth_to_mm(1.2344), 1234);
        assert_eq!(depth_to_mm(1.2346), 1235);
        assert_eq!(depth_to_mm(70.0), 0);
        assert_eq!(depth_to_mm(f32::NAN), 0);
        assert_eq!(depth_to_mm(0.0), 0);
    }
}
