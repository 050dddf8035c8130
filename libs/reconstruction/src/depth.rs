//! Depth sources: the renderer's exact depth (`GroundTruth`), a depth sensor's published
//! noise model (`Sensor`), depth from colour by multi-view stereo (`Stereo`,
//! [`crate::stereo`]), and the hook where any other image-only estimator (a monocular
//! network, say) plugs in ([`DepthEstimator`]).
//!
//! The Kinect v1 preset follows Nguyen, Izadi & Lovell (2012, "Modeling Kinect Sensor Noise
//! for Improved 3D Reconstruction and Tracking"): the axial σ_z(z, θ) is
//! 0.0012 + 0.0019 (z − 0.4)² plus 0.0001/√z · θ² / (π/2 − θ)² metres, and the lateral σ_L(θ)
//! is 0.8 + 0.035 θ / (π/2 − θ) pixels, θ the angle between the ray and the surface normal.
//! Quantisation follows Khoshelham & Elberink (2012): 1/8-pixel disparity steps with a 580 px
//! focal length and a 7.5 cm baseline (a depth step of about 2.85 mm · z²). The range is
//! 0.4–4 m, and pixels drop out at grazing angles (the structured-light pattern is lost), with
//! a probability rising linearly from 60° to 85°. Every frame is seeded from
//! `rng::stream(seed, "mapping.depth_noise", frame·2²⁰ + row)`, one stream per image row, so
//! the noise is the same for any thread count.

use glam::Vec3;
use panofleet_engine::resources::Parallelism;
use panofleet_engine::rng::stream;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::frame::{FrameKey, PosedImage, Projection, noise_seed};
use crate::stereo::{StereoDepth, StereoSettings};
use panofleet_engine::rng::NormalStream;

/// Errors of depth estimation.
#[derive(Debug, thiserror::Error)]
pub enum DepthError {
    /// The frame lacks an input the source needs.
    #[error("the depth source `{source_name}` needs {what}, which this frame does not have")]
    MissingInput {
        /// The source's name.
        source_name: String,
        /// The missing input.
        what: &'static str,
    },
    /// An estimator failed.
    #[error("the depth estimator `{source_name}` failed: {message}")]
    Estimator {
        /// The estimator's name.
        source_name: String,
        /// Why.
        message: String,
    },
}

/// A depth image an estimator made (metres, the projection's depth kind, 0 = none) and,
/// optionally, each pixel's confidence: fusion weights the pixel's observation by it
/// (0 = not fused, 1 = as a measured depth).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EstimatedDepth {
    /// Depth per pixel.
    pub depth: Vec<f32>,
    /// Weight per pixel, if the estimator gives one.
    pub weight: Option<Vec<f32>>,
}

/// Anything that turns a posed image into a depth image: the noise models here, and
/// image-only estimators that read only the colour and the pose ([`crate::stereo`]; a
/// multi-view estimator keeps earlier frames: `&mut self`). The fusion front door
/// ([`crate::fusion::FrameFusion`]) calls it once per image, with the pose the pose source
/// gave it.
pub trait DepthEstimator: Send + Sync {
    /// A short name for messages.
    fn name(&self) -> &str;

    /// The depth of `image` (named `key`, see the seeding rule of [`crate::fusion`]);
    /// `None` keeps the image's own depth as it is.
    fn estimate(
        &mut self,
        image: &PosedImage<'_>,
        key: FrameKey,
        parallelism: &Parallelism,
    ) -> Result<Option<EstimatedDepth>, DepthError>;
}

/// A depth sensor with a published noise model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SensorPreset {
    /// Microsoft Kinect v1 (structured light), Nguyen et al. 2012.
    KinectV1,
}

impl SensorPreset {
    /// The preset's parameters.
    pub fn model(self) -> SensorNoise {
        match self {
            SensorPreset::KinectV1 => SensorNoise {
                axial_base: 0.0012,
                axial_quadratic: 0.0019,
                axial_reference_depth: 0.4,
                axial_angular: 0.0001,
                lateral_base_px: 0.8,
                lateral_angular_px: 0.035,
                quantise: true,
                disparity_focal_px: 580.0,
                baseline: 0.075,
                disparity_step_px: 0.125,
                min_range: 0.4,
                max_range: 4.0,
                dropout_start_deg: 60.0,
                dropout_end_deg: 85.0,
            },
        }
    }
}

/// Where a fusion run takes its depth from. Written `GroundTruth`, `Sensor(KinectV1)` or
/// `Stereo(downsample: 2, hypotheses: 96)` — stereo's settings as the variant's own fields,
/// each optional (in RON and JSON alike).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(from = "DepthModelForm", into = "DepthModelForm")]
pub enum DepthModel {
    /// The renderer's (or dataset's) depth as it is.
    #[default]
    GroundTruth,
    /// The depth with a sensor's noise model applied.
    Sensor(SensorPreset),
    /// Depth from colour alone: multi-view stereo over each stream's recent frames
    /// ([`crate::stereo`]); the image's own depth is never read.
    Stereo(StereoSettings),
}

/// The written form of [`DepthModel`] for the settings fields `$field: $ty` of
/// [`StereoSettings`] (every one must be listed: the conversion builds the struct from them).
macro_rules! depth_model_form {
    ($($field:ident: $ty:ty),* $(,)?) => {
        /// The written form of [`DepthModel`]: stereo's settings as the variant's own fields,
        /// a field left out keeping its default.
        #[derive(Clone, Copy, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        enum DepthModelForm {
            GroundTruth,
            Sensor(SensorPreset),
            Stereo {
                $(
                    #[serde(default, skip_serializing_if = "Option::is_none")]
                    $field: Option<$ty>,
                )*
            },
        }

        impl From<DepthModelForm> for DepthModel {
            fn from(form: DepthModelForm) -> Self {
                match form {
                    DepthModelForm::GroundTruth => DepthModel::GroundTruth,
                    DepthModelForm::Sensor(p) => DepthModel::Sensor(p),
                    DepthModelForm::Stereo { $($field),* } => {
                        let d = StereoSettings::default();
                        DepthModel::Stereo(StereoSettings {
                            $($field: $field.unwrap_or(d.$field)),*
                        })
                    }
                }
            }
        }

        impl From<DepthModel> for DepthModelForm {
            fn from(model: DepthModel) -> Self {
                match model {
                    DepthModel::GroundTruth => DepthModelForm::GroundTruth,
                    DepthModel::Sensor(p) => DepthModelForm::Sensor(p),
                    DepthModel::Stereo(s) => DepthModelForm::Stereo {
                        $($field: Some(s.$field)),*
                    },
                }
            }
        }
    };
}

depth_model_form!(
    hypotheses: u32,
    min_depth: f32,
    max_depth: f32,
    window: u32,
    neighbours: u32,
    baseline: f32,
    min_baseline: f32,
    max_baseline: f32,
    max_axis_angle_deg: f32,
    smoothness_small: f32,
    smoothness_large: f32,
    uniqueness: f32,
    min_texture: f32,
    consistent_partners: u32,
    consistency_tolerance: f32,
    min_parallax_deg: f32,
    downsample: u32,
    refine_hypotheses: u32,
);

impl DepthModel {
    /// A short name for messages and tables.
    pub fn name(&self) -> &'static str {
        match self {
            DepthModel::GroundTruth => "ground truth",
            DepthModel::Sensor(SensorPreset::KinectV1) => "Kinect v1",
            DepthModel::Stereo(_) => "stereo",
        }
    }

    /// Checks the model's settings; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        match self {
            DepthModel::Stereo(s) => s.validate(),
            _ => Ok(()),
        }
    }

    /// The estimator of this model, its noise seeded from `seed` (checked settings).
    pub fn estimator(&self, seed: u64) -> Result<Box<dyn DepthEstimator>, String> {
        Ok(match *self {
            DepthModel::GroundTruth => Box::new(RenderedDepth),
            DepthModel::Sensor(preset) => Box::new(SensorDepth { preset, seed }),
            DepthModel::Stereo(s) => Box::new(StereoDepth::new(s)?),
        })
    }

    /// Whether the model reads the image's own depth (stereo reads only colour and poses).
    pub fn reads_depth(&self) -> bool {
        !matches!(self, DepthModel::Stereo(_))
    }
}

/// The image's own depth as it is (`DepthModel::GroundTruth`).
struct RenderedDepth;

impl DepthEstimator for RenderedDepth {
    fn name(&self) -> &str {
        DepthModel::GroundTruth.name()
    }

    fn estimate(
        &mut self,
        _image: &PosedImage<'_>,
        _key: FrameKey,
        _parallelism: &Parallelism,
    ) -> Result<Option<EstimatedDepth>, DepthError> {
        Ok(None)
    }
}

/// A sensor's noise model applied to the image's depth, seeded by the front door's rule
/// (`DepthModel::Sensor`).
struct SensorDepth {
    preset: SensorPreset,
    seed: u64,
}

impl DepthEstimator for SensorDepth {
    fn name(&self) -> &str {
        DepthModel::Sensor(self.preset).name()
    }

    fn estimate(
        &mut self,
        image: &PosedImage<'_>,
        key: FrameKey,
        parallelism: &Parallelism,
    ) -> Result<Option<EstimatedDepth>, DepthError> {
        Ok(Some(EstimatedDepth {
            depth: self.preset.model().apply(
                &image.projection,
                image.depth,
                noise_seed(self.seed, key.stream),
                key.image,
                parallelism,
            ),
            weight: None,
        }))
    }
}

/// Parameters of a structured-light depth sensor's noise (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorNoise {
    /// Axial σ at the reference depth, metres (0.0012).
    pub axial_base: f32,
    /// Quadratic growth of the axial σ, metres per m² (0.0019).
    pub axial_quadratic: f32,
    /// Depth of the smallest axial σ, metres (0.4).
    pub axial_reference_depth: f32,
    /// Angular term of the axial σ, metres·√m (0.0001).
    pub axial_angular: f32,
    /// Lateral σ at normal incidence, pixels (0.8).
    pub lateral_base_px: f32,
    /// Angular growth of the lateral σ, pixels (0.035).
    pub lateral_angular_px: f32,
    /// Whether depth is quantised to disparity steps.
    pub quantise: bool,
    /// Focal length of the disparity computation, pixels (580).
    pub disparity_focal_px: f32,
    /// Projector–camera baseline, metres (0.075).
    pub baseline: f32,
    /// Disparity resolution, pixels (1/8).
    pub disparity_step_px: f32,
    /// Nearest measurable depth, metres.
    pub min_range: f32,
    /// Farthest measurable depth, metres.
    pub max_range: f32,
    /// Incidence angle where dropout starts, degrees.
    pub dropout_start_deg: f32,
    /// Incidence angle where every pixel drops out, degrees.
    pub dropout_end_deg: f32,
}

impl SensorNoise {
    /// Axial standard deviation (metres) at depth `z` (metres) and incidence `theta`
    /// (radians).
    pub fn axial_sigma(&self, z: f32, theta: f32) -> f32 {
        let dz = z - self.axial_reference_depth;
        let grazing = (std::f32::consts::FRAC_PI_2 - theta).max(1e-3);
        self.axial_base
            + self.axial_quadratic * dz * dz
            + self.axial_angular / z.max(1e-3).sqrt() * theta * theta / (grazing * grazing)
    }

    /// Lateral standard deviation (pixels) at incidence `theta` (radians).
    pub fn lateral_sigma_px(&self, theta: f32) -> f32 {
        let grazing = (std::f32::consts::FRAC_PI_2 - theta).max(1e-3);
        self.lateral_base_px + self.lateral_angular_px * theta / grazing
    }

    /// `z` (metres) rounded to the sensor's disparity steps.
    pub fn quantise(&self, z: f32) -> f32 {
        if !self.quantise || !(z > 0.0) {
            return z;
        }
        let fb = self.disparity_focal_px * self.baseline;
        let disparity = fb / z;
        let q = (disparity / self.disparity_step_px).round() * self.disparity_step_px;
        if q > 0.0 { fb / q } else { 0.0 }
    }

    /// Probability that a pixel at incidence `theta` (radians) returns nothing.
    pub fn dropout_probability(&self, theta: f32) -> f32 {
        let deg = theta.to_degrees();
        ((deg - self.dropout_start_deg) / (self.dropout_end_deg - self.dropout_start_deg).max(1e-6))
            .clamp(0.0, 1.0)
    }

    /// The noisy version of `depth` (metres, the projection's depth kind; 0 = none) for the
    /// `frame_id`-th frame: lateral displacement, axial noise, quantisation, range limits and
    /// grazing-angle dropout. Incidence angles come from normals estimated on `depth`.
    pub fn apply(
        &self,
        projection: &Projection,
        depth: &[f32],
        seed: u64,
        frame_id: u64,
        parallelism: &Parallelism,
    ) -> Vec<f32> {
        let w = projection.width() as usize;
        let h = projection.height() as usize;
        let mut out = vec![0.0f32; w * h];
        if depth.len() != w * h {
            return out;
        }
        let point = |c: usize, r: usize| -> Option<Vec3> {
            let d = depth[r * w + c];
            (d > 0.0 && d.is_finite()).then(|| projection.ray(c as f32, r as f32) * d)
        };
        let erp = matches!(projection, Projection::Equirectangular { .. });
        let incidence = |c: usize, r: usize| -> f32 {
            let Some(p) = point(c, r) else { return 0.0 };
            let horizontal = |dc: i64| {
                let cc = c as i64 + dc;
                let cc = if erp { cc.rem_euclid(w as i64) } else { cc };
                (cc >= 0 && cc < w as i64)
                    .then(|| point(cc as usize, r))
                    .flatten()
            };
            let vertical = |dr: i64| {
                let rr = r as i64 + dr;
                (rr >= 0 && rr < h as i64)
                    .then(|| point(c, rr as usize))
                    .flatten()
            };
            let dx = match (horizontal(1), horizontal(-1)) {
                (Some(a), Some(b)) => a - b,
                (Some(a), None) => a - p,
                (None, Some(b)) => p - b,
                _ => return 0.0,
            };
            let dy = match (vertical(1), vertical(-1)) {
                (Some(a), Some(b)) => a - b,
                (Some(a), None) => a - p,
                (None, Some(b)) => p - b,
                _ => return 0.0,
            };
            let n = dx.cross(dy);
            let len = n.length() * p.length();
            if !(len > 0.0) {
                return 0.0;
            }
            (n.dot(p).abs() / len).clamp(0.0, 1.0).acos()
        };
        parallelism.for_each_chunk_mut(&mut out, w, |r, row| {
            let id = (frame_id << 20) | r as u64;
            let mut normal = NormalStream::new(stream(seed, "mapping.depth_noise", id));
            let mut uniform = stream(seed, "mapping.depth_dropout", id);
            for (c, value) in row.iter_mut().enumerate() {
                // Draw the same number of variates for every pixel (reproducible per row).
                let (n1, n2, n3) = (normal.sample(), normal.sample(), normal.sample());
                let drop_draw = (uniform.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
                let theta = incidence(c, r);
                let sl = self.lateral_sigma_px(theta);
                let mut sc = (c as f64 + n1 * sl as f64).round() as i64;
                let sr = ((r as f64 + n2 * sl as f64).round() as i64).clamp(0, h as i64 - 1);
                if erp {
                    sc = sc.rem_euclid(w as i64);
                } else {
                    sc = sc.clamp(0, w as i64 - 1);
                }
                let d = depth[sr as usize * w + sc as usize];
                if !(d > 0.0 && d.is_finite()) {
                    continue;
                }
                let noisy = d + (n3 as f32) * self.axial_sigma(d, theta);
                let z = self.quantise(noisy);
                if !(z >= self.min_range && z <= self.max_range) {
                    continue;
                }
                if drop_draw < self.dropout_probability(theta) {
                    continue;
                }
                *value = z;
            }
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use panofleet_render::PinholeIntrinsics;

    fn wall(z: f32) -> (Projection, Vec<f32>) {
        let k = PinholeIntrinsics::from_fov(64, 48, 0.6, 0.45);
        (Projection::Pinhole(k), vec![z; 64 * 48])
    }

    #[test]
    fn axial_sigma_on_a_flat_wall_matches_the_formula() {
        let mut m = SensorPreset::KinectV1.model();
        m.quantise = false;
        let par = Parallelism::serial();
        for z in [1.0f32, 2.0, 3.0] {
            let (p, depth) = wall(z);
            let mut all = Vec::new();
            for f in 0..6 {
                all.extend(m.apply(&p, &depth, 5, f, &par));
            }
            let valid: Vec<f64> = all
                .iter()
                .filter(|v| **v > 0.0)
                .map(|v| *v as f64)
                .collect();
            assert!(
                valid.len() > all.len() * 9 / 10,
                "no dropout at normal incidence"
            );
            let mean = valid.iter().sum::<f64>() / valid.len() as f64;
            let var = valid.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / valid.len() as f64;
            let expect = 0.0012 + 0.0019 * (z as f64 - 0.4).powi(2);
            assert!((mean - z as f64).abs() < 3.0 * expect / (valid.len() as f64).sqrt() + 1e-5);
            let sigma = var.sqrt();
            assert!(
                (sigma / expect - 1.0).abs() < 0.05,
                "z {z}: σ {sigma} vs {expect}"
            );
        }
    }

    #[test]
    fn same_seed_same_noise_other_frame_other_noise() {
        let m = SensorPreset::KinectV1.model();
        let par2 = Parallelism::with_threads(2);
        let (p, depth) = wall(2.0);
        let a = m.apply(&p, &depth, 9, 3, &Parallelism::serial());
        assert_eq!(a, m.apply(&p, &depth, 9, 3, &par2));
        assert_ne!(a, m.apply(&p, &depth, 9, 4, &par2));
        assert_ne!(a, m.apply(&p, &depth, 10, 3, &par2));
    }

    #[test]
    fn quantisation_range_and_grazing_dropout() {
        let m = SensorPreset::KinectV1.model();
        let q = m.quantise(2.003);
        // Step at 2 m ≈ 2.85 mm · 4 = 11.5 mm: 2.003 m rounds to the step at exactly 2 m.
        assert!((q - 2.0).abs() < 1e-6, "{q}");
        assert!((m.quantise(2.007) - 2.0).abs() > 0.01);
        assert_eq!(m.quantise(m.quantise(3.0)), m.quantise(3.0));
        let (p, depth) = wall(5.0);
        assert!(
            m.apply(&p, &depth, 1, 0, &Parallelism::serial())
                .iter()
                .all(|v| *v == 0.0)
        );
        assert_eq!(m.dropout_probability(0.5), 0.0);
        assert_eq!(m.dropout_probability(86f32.to_radians()), 1.0);
        // A floor seen at a grazing angle loses most pixels.
        let k = PinholeIntrinsics::from_fov(64, 48, 0.6, 0.45);
        let proj = Projection::Pinhole(k);
        // Camera 0.2 m above a plane y = 0.2 (y down): depth z = 0.2 / ((row − cy)/fy).
        let mut floor = vec![0.0f32; 64 * 48];
        for r in 0..48 {
            let t = (r as f64 - k.cy) / k.fy;
            for c in 0..64 {
                if t > 0.0 {
                    floor[r * 64 + c] = (0.05 / t) as f32;
                }
            }
        }
        let noisy = m.apply(&proj, &floor, 1, 0, &Parallelism::serial());
        let far_rows = (25..30)
            .flat_map(|r| (0..64).map(move |c| (r, c)))
            .filter(|&(r, c)| floor[r * 64 + c] >= 0.4 && floor[r * 64 + c] <= 4.0)
            .count();
        let kept_grazing = (25..30)
            .flat_map(|r| (0..64).map(move |c| (r, c)))
            .filter(|&(r, c)| noisy[r * 64 + c] > 0.0)
            .count();
        assert!(
            kept_grazing < far_rows / 2,
            "{kept_grazing} of {far_rows} kept at grazing rows"
        );
    }
}
