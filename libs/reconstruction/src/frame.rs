//! Posed camera frames for fusion, with exactly the conventions of docs/capture.md: pinhole
//! frames carry the z-depth along the optical axis with OpenCV intrinsics (pixel centres at
//! integers), equirectangular (ERP) frames carry the range along the ray with column
//! c ↔ longitude λ = ((c + 0.5)/W − 0.5)·360° and row r ↔ latitude φ = (0.5 − (r + 0.5)/H)·180°;
//! poses are camera-to-world with OpenCV camera axes (x right, y down, z forward).

use glam::{DMat3, Mat3, Vec3};

use panofleet_render::{CameraPose, PinholeIntrinsics, RenderedImage};

/// Errors of frame inputs.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FrameError {
    /// The image has no pixels.
    #[error("the frame is empty ({width}×{height}); use a frame of at least 1×1 pixels")]
    Empty {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// A buffer does not have one entry (three for colour) per pixel.
    #[error("{what} has {got} values, the {width}×{height} frame needs {expected}")]
    Size {
        /// Which buffer (`depth`, `colour`, `mask`, `labels`).
        what: &'static str,
        /// Values present.
        got: usize,
        /// Values needed.
        expected: usize,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The pose has a NaN or infinite entry, or is not a rigid transform.
    #[error("the camera pose is not a finite rigid transform: {0}")]
    Pose(String),
    /// The intrinsics have a zero, negative or non-finite focal length or principal point.
    #[error("the intrinsics are not usable: {0}")]
    Intrinsics(String),
}

/// How a frame's pixels map to rays, and what its depth measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// A pinhole camera; depth is the z-depth along the optical axis.
    Pinhole(PinholeIntrinsics),
    /// An equirectangular panorama; depth is the range along the ray.
    Equirectangular {
        /// Width, pixels (360° of longitude).
        width: u32,
        /// Height, pixels (180° of latitude).
        height: u32,
    },
}

impl Projection {
    /// The share of the whole sphere of directions the image sees: 1 for an ERP, Ω / 4π for
    /// a pinhole, Ω = 4·asin(tx·ty / √((1 + tx²)(1 + ty²))) the solid angle of its pyramid
    /// (tx, ty the half-width and half-height over the focal lengths).
    pub fn sphere_share(&self) -> f64 {
        match self {
            Projection::Equirectangular { .. } => 1.0,
            Projection::Pinhole(k) => {
                let tx = 0.5 * k.width as f64 / k.fx;
                let ty = 0.5 * k.height as f64 / k.fy;
                let omega = 4.0 * (tx * ty / ((1.0 + tx * tx) * (1.0 + ty * ty)).sqrt()).asin();
                omega / (4.0 * std::f64::consts::PI)
            }
        }
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        match self {
            Projection::Pinhole(k) => k.width,
            Projection::Equirectangular { width, .. } => *width,
        }
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        match self {
            Projection::Pinhole(k) => k.height,
            Projection::Equirectangular { height, .. } => *height,
        }
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width() as usize * self.height() as usize
    }

    /// Checks the size and intrinsics.
    pub fn validate(&self) -> Result<(), FrameError> {
        let (w, h) = (self.width(), self.height());
        if w == 0 || h == 0 {
            return Err(FrameError::Empty {
                width: w,
                height: h,
            });
        }
        if let Projection::Pinhole(k) = self {
            let ok = [k.fx, k.fy].iter().all(|f| *f > 0.0 && f.is_finite())
                && k.cx.is_finite()
                && k.cy.is_finite();
            if !ok {
                return Err(FrameError::Intrinsics(format!(
                    "fx {} fy {} cx {} cy {}",
                    k.fx, k.fy, k.cx, k.cy
                )));
            }
        }
        Ok(())
    }

    /// The camera-frame point `p` (metres) as (column, row, depth): continuous pixel
    /// coordinates (centres at integers) and the depth this projection stores (z for a
    /// pinhole, range for an ERP). `None` behind a pinhole camera or at the optical centre.
    #[inline]
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        match self {
            Projection::Pinhole(k) => {
                if !(p.z > 0.0) {
                    return None;
                }
                let inv = 1.0 / p.z;
                Some((
                    k.fx as f32 * p.x * inv + k.cx as f32,
                    k.fy as f32 * p.y * inv + k.cy as f32,
                    p.z,
                ))
            }
            Projection::Equirectangular { width, height } => {
                let horizontal = (p.x * p.x + p.z * p.z).sqrt();
                let range = (horizontal * horizontal + p.y * p.y).sqrt();
                if !(range > 0.0) {
                    return None;
                }
                let lon = p.x.atan2(p.z);
                let lat = (-p.y).atan2(horizontal);
                Some((
                    (lon * std::f32::consts::FRAC_1_PI * 0.5 + 0.5) * *width as f32 - 0.5,
                    (-lat * std::f32::consts::FRAC_1_PI + 0.5) * *height as f32 - 0.5,
                    range,
                ))
            }
        }
    }

    /// The camera-frame ray through pixel (`col`, `row`) scaled so that `ray · depth` is the
    /// point at that stored depth: (x/z, y/z, 1) for a pinhole, the unit direction for an ERP.
    #[inline]
    pub fn ray(&self, col: f32, row: f32) -> Vec3 {
        match self {
            Projection::Pinhole(k) => Vec3::new(
                (col - k.cx as f32) / k.fx as f32,
                (row - k.cy as f32) / k.fy as f32,
                1.0,
            ),
            Projection::Equirectangular { width, height } => {
                let lon = ((col + 0.5) / *width as f32 - 0.5) * std::f32::consts::TAU;
                let lat = (0.5 - (row + 0.5) / *height as f32) * std::f32::consts::PI;
                let (sl, cl) = lon.sin_cos();
                let (sp, cp) = lat.sin_cos();
                Vec3::new(cp * sl, -sp, cp * cl)
            }
        }
    }

    /// The nearest pixel (column, row) to continuous coordinates, `None` outside the image.
    /// ERP columns wrap around; rows are clamped to the poles.
    #[inline]
    pub fn nearest_pixel(&self, col: f32, row: f32) -> Option<(usize, usize)> {
        let (w, h) = (self.width() as f32, self.height() as f32);
        match self {
            Projection::Pinhole(_) => {
                if !(col >= -0.5 && col < w - 0.5 && row >= -0.5 && row < h - 0.5) {
                    return None;
                }
                Some(((col + 0.5) as usize, (row + 0.5) as usize))
            }
            Projection::Equirectangular { width, height } => {
                if !(col.is_finite() && row.is_finite()) {
                    return None;
                }
                let c = (col + 0.5).floor() as i64;
                let c = c.rem_euclid(*width as i64) as usize;
                let r = ((row + 0.5).floor() as i64).clamp(0, *height as i64 - 1) as usize;
                Some((c, r))
            }
        }
    }
}

/// A rigid camera transform in single precision: `p_camera = rotation · p_world + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldToCamera {
    /// Rotation world → camera.
    pub rotation: Mat3,
    /// Translation, metres.
    pub translation: Vec3,
    /// Camera centre in the world, metres.
    pub centre: Vec3,
    /// Rotation camera → world.
    pub camera_to_world: Mat3,
}

impl WorldToCamera {
    /// The inverse of a camera-to-world pose (computed in double precision).
    pub fn of_pose(pose: &CameraPose) -> Self {
        let r: DMat3 = pose.rotation();
        let c = pose.centre();
        let rt = r.transpose();
        Self {
            rotation: rt.as_mat3(),
            translation: (-(rt * c)).as_vec3(),
            centre: c.as_vec3(),
            camera_to_world: r.as_mat3(),
        }
    }

    /// World point → camera frame.
    #[inline]
    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }
}

/// Checks that a pose is finite and rigid (orthonormal rotation within 1e-3, last row
/// 0 0 0 1).
pub fn validate_pose(pose: &CameraPose) -> Result<(), FrameError> {
    let m = pose.camera_to_world;
    if !m.to_cols_array().iter().all(|v| v.is_finite()) {
        return Err(FrameError::Pose("it has a NaN or infinite entry".into()));
    }
    let r = pose.rotation();
    let err = (r.transpose() * r - DMat3::IDENTITY)
        .to_cols_array()
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    if err > 1e-3 || (r.determinant() - 1.0).abs() > 1e-3 {
        return Err(FrameError::Pose(format!(
            "its rotation is not orthonormal (error {err:.2e}, determinant {:.4})",
            r.determinant()
        )));
    }
    let row = m.row(3);
    if row.x != 0.0 || row.y != 0.0 || row.z != 0.0 || (row.w - 1.0).abs() > 1e-9 {
        return Err(FrameError::Pose(format!(
            "its last row is {} {} {} {}, not 0 0 0 1",
            row.x, row.y, row.z, row.w
        )));
    }
    Ok(())
}

/// A borrowed posed frame: what the integrators read.
#[derive(Clone, Copy, Debug)]
pub struct DepthFrame<'a> {
    /// Pixel ↔ ray mapping.
    pub projection: Projection,
    /// Camera-to-world pose (OpenCV axes).
    pub pose: CameraPose,
    /// Depth per pixel, metres (z-depth for a pinhole, range for an ERP), row-major, row 0
    /// at the top; 0, negative or non-finite = no measurement.
    pub depth: &'a [f32],
    /// sRGB colour, 3 bytes per pixel, if any (voxels stay black without).
    pub colour: Option<&'a [u8]>,
    /// Per pixel: `false` = ignore this pixel (e.g. the camera operator's label).
    pub mask: Option<&'a [bool]>,
    /// Per pixel: the weight of its observation (a depth estimator's confidence; `None` = 1
    /// everywhere, 0 = not fused).
    pub weight: Option<&'a [f32]>,
}

impl DepthFrame<'_> {
    /// Checks sizes, intrinsics and the pose.
    pub fn validate(&self) -> Result<(), FrameError> {
        self.projection.validate()?;
        let n = self.projection.pixels();
        let (width, height) = (self.projection.width(), self.projection.height());
        let check = |what, got: usize, expected| {
            if got == expected {
                Ok(())
            } else {
                Err(FrameError::Size {
                    what,
                    got,
                    expected,
                    width,
                    height,
                })
            }
        };
        check("depth", self.depth.len(), n)?;
        if let Some(c) = self.colour {
            check("colour", c.len(), 3 * n)?;
        }
        if let Some(m) = self.mask {
            check("mask", m.len(), n)?;
        }
        if let Some(w) = self.weight {
            check("weight", w.len(), n)?;
        }
        validate_pose(&self.pose)
    }

    /// The measured depth at pixel `i` after the mask, `None` when there is none.
    #[inline]
    pub fn depth_at(&self, i: usize) -> Option<f32> {
        let d = self.depth[i];
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        if let Some(m) = self.mask
            && !m[i]
        {
            return None;
        }
        if let Some(w) = self.weight
            && !(w[i] > 0.0)
        {
            return None;
        }
        Some(d)
    }
}

/// An owned posed frame: images as read from a dataset or rendered.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Pixel ↔ ray mapping.
    pub projection: Projection,
    /// Camera-to-world pose (OpenCV axes).
    pub pose: CameraPose,
    /// Depth, metres (see [`DepthFrame::depth`]).
    pub depth: Vec<f32>,
    /// sRGB colour, 3 bytes per pixel.
    pub colour: Option<Vec<u8>>,
    /// Semantic labels ([`panofleet_render::SemanticLabel`] bytes), one per pixel.
    pub labels: Option<Vec<u8>>,
}

impl Frame {
    /// A frame from a rendered image (its depth, colour and labels).
    pub fn from_render(projection: Projection, pose: CameraPose, image: &RenderedImage) -> Self {
        Self {
            projection,
            pose,
            depth: image.depth.clone(),
            colour: Some(image.rgb.clone()),
            labels: Some(image.labels.clone()),
        }
    }

    /// The mask that ignores every pixel whose label is in `ignore` (`None` without labels
    /// or with nothing to ignore).
    pub fn label_mask(&self, ignore: &[u8]) -> Option<Vec<bool>> {
        if ignore.is_empty() {
            return None;
        }
        self.labels
            .as_ref()
            .map(|l| l.iter().map(|v| !ignore.contains(v)).collect())
    }

    /// The borrowed view, with an optional mask.
    pub fn view<'a>(&'a self, mask: Option<&'a [bool]>) -> DepthFrame<'a> {
        DepthFrame {
            projection: self.projection,
            pose: self.pose,
            depth: &self.depth,
            colour: self.colour.as_deref(),
            mask,
            weight: None,
        }
    }
}

/// The golden-ratio constant that spreads stream numbers over the seed space.
const PHI: u64 = 0x9E37_79B9_7F4A_7C15;

/// The seed of the depth noise of stream `stream` under `seed` (the seeding rule of
/// [`crate::fusion`]).
pub fn noise_seed(seed: u64, stream: u64) -> u64 {
    seed ^ (stream + 1).wrapping_mul(PHI)
}

/// Where an image stands: its stream and its index there (the seeding rule of
/// [`crate::fusion`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FrameKey {
    /// The stream: a camera id, or a sequence's number in a fusion run.
    pub stream: u64,
    /// The image's index in its stream.
    pub image: u64,
}

/// A posed image to fuse, borrowed (rendered frames are fused without a copy).
#[derive(Clone, Copy, Debug)]
pub struct PosedImage<'a> {
    /// Pixel ↔ ray mapping.
    pub projection: Projection,
    /// Camera-to-world pose as captured (the pose source may drift it).
    pub pose: CameraPose,
    /// Depth, metres (z-depth for a pinhole, range for an ERP; 0 = none), as captured.
    pub depth: &'a [f32],
    /// sRGB colour, 3 bytes per pixel.
    pub colour: Option<&'a [u8]>,
    /// Semantic label bytes, one per pixel.
    pub labels: Option<&'a [u8]>,
}

impl<'a> PosedImage<'a> {
    /// A rendered image (depth, colour and labels) at `pose`.
    pub fn rendered(projection: Projection, pose: CameraPose, image: &'a RenderedImage) -> Self {
        Self {
            projection,
            pose,
            depth: &image.depth,
            colour: Some(&image.rgb),
            labels: Some(&image.labels),
        }
    }

    /// A frame read from disk.
    pub fn of_frame(frame: &'a Frame) -> Self {
        Self {
            projection: frame.projection,
            pose: frame.pose,
            depth: &frame.depth,
            colour: frame.colour.as_deref(),
            labels: frame.labels.as_deref(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use panofleet_engine::camera::CameraPlacement;

    #[test]
    fn erp_projection_follows_capture_conventions() {
        let p = Projection::Equirectangular {
            width: 64,
            height: 32,
        };
        // The centre column looks along +z; a point to the right (+x) is at longitude +90°,
        // column 3W/4 − 0.5; up (−y) is row 0 side.
        let (c, r, d) = p.project(Vec3::new(0.0, 0.0, 2.0)).unwrap();
        assert!((c - 31.5).abs() < 1e-4 && (r - 15.5).abs() < 1e-4 && (d - 2.0).abs() < 1e-6);
        let (c, _, _) = p.project(Vec3::new(1.0, 0.0, 0.0)).unwrap();
        assert!((c - 47.5).abs() < 1e-4, "{c}");
        let (_, r, _) = p.project(Vec3::new(0.0, -1.0, 1.0)).unwrap();
        assert!((r - 7.5).abs() < 1e-3, "45° up is row H/4 − 0.5: {r}");
        // ray() inverts project() at pixel centres.
        for (col, row) in [(0.0, 0.0), (10.0, 20.0), (63.0, 31.0)] {
            let dir = p.ray(col, row);
            assert!((dir.length() - 1.0).abs() < 1e-5);
            let (c2, r2, _) = p.project(dir * 3.0).unwrap();
            assert!(
                (c2 - col).abs() < 1e-3 && (r2 - row).abs() < 1e-3,
                "{col} {row}"
            );
        }
        assert_eq!(p.nearest_pixel(-0.6, 3.2), Some((63, 3)));
        assert_eq!(p.nearest_pixel(63.6, -3.0), Some((0, 0)));
    }

    #[test]
    fn pinhole_projection_round_trips_and_rejects_behind() {
        let k = PinholeIntrinsics::from_fov(40, 30, 1.2, 0.9);
        let p = Projection::Pinhole(k);
        let ray = p.ray(3.0, 25.0);
        let (c, r, z) = p.project(ray * 2.5).unwrap();
        assert!((c - 3.0).abs() < 1e-4 && (r - 25.0).abs() < 1e-4 && (z - 2.5).abs() < 1e-6);
        assert!(p.project(Vec3::new(0.0, 0.0, -1.0)).is_none());
        assert_eq!(p.nearest_pixel(-0.4, 29.4), Some((0, 29)));
        assert_eq!(p.nearest_pixel(39.5, 0.0), None);
    }

    #[test]
    fn six_cube_faces_see_one_sphere_as_an_erp_does() {
        let erp = Projection::Equirectangular {
            width: 64,
            height: 32,
        };
        assert_eq!(erp.sphere_share(), 1.0);
        let face = Projection::Pinhole(PinholeIntrinsics::from_fov(
            512,
            512,
            90f64.to_radians(),
            90f64.to_radians(),
        ));
        let six = 6.0 * face.sphere_share();
        assert!((six - 1.0).abs() < 0.01, "six faces: {six}");
        let narrow = Projection::Pinhole(PinholeIntrinsics::from_fov(
            640,
            480,
            72f64.to_radians(),
            56f64.to_radians(),
        ));
        assert!((0.08..0.1).contains(&narrow.sphere_share()));
    }

    #[test]
    fn pose_checks_name_the_problem() {
        let mut pose = CameraPose::level(&CameraPlacement {
            position: DVec3::new(1.0, 2.0, 1.0),
            yaw: 0.3,
        });
        assert!(validate_pose(&pose).is_ok());
        let t = WorldToCamera::of_pose(&pose);
        assert!(t.apply(Vec3::new(1.0, 2.0, 1.0)).length() < 1e-6);
        pose.camera_to_world.x_axis.y = f64::NAN;
        assert!(matches!(validate_pose(&pose), Err(FrameError::Pose(m)) if m.contains("NaN")));
    }
}
