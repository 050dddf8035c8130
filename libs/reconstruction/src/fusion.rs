//! The fusion front door: one posed image into a TSDF map — its depth through the depth
//! source, its pose through the pose source, its pixels through the label mask, then the
//! integrator ([`crate::integrate`]). The Map stage, `panofleet fuse`, the studies and the
//! benchmark all fuse through [`FrameFusion::fuse`]; a new depth source (stereo from colour,
//! say) is a new [`DepthEstimator`] handed to [`FrameFusion::with_depth_source`], added once.
//!
//! # Seeding rule
//! Every image is named by a [`FrameKey`]: the stream it belongs to (a camera of a running
//! capture, a sequence folder of a fusion run) and its index in that stream. Depth noise of the
//! image is drawn from `rng::stream(seed ^ (stream + 1)·φ, "mapping.depth_noise", image)`
//! (φ = 0x9E37_79B9_7F4A_7C15, [`crate::frame::noise_seed`]), and pose drift walks along each stream from
//! `rng::stream(seed, "mapping.pose_drift", stream)` ([`PoseDrift::new`]). So an image gets
//! the same noise whatever else is fused with it (paired comparisons), and the map is the same
//! for any thread count.

use std::collections::BTreeMap;
use std::time::Instant;

use panofleet_engine::resources::Parallelism;
use panofleet_render::CameraPose;

use crate::depth::{DepthError, DepthEstimator, DepthModel};
use crate::frame::{DepthFrame, FrameError, FrameKey, PosedImage};
use crate::integrate::{IntegrationOptions, IntegrationStats, integrate};
use crate::pose_drift::{PoseDrift, PoseSource};
use crate::volume::TsdfVolume;

/// How frames are fused: integrator settings, the sources of depth and poses, the seed of
/// both, and the labels whose pixels are never fused.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FusionSettings {
    /// The integrator's settings.
    pub integration: IntegrationOptions,
    /// Where depth comes from.
    pub depth: DepthModel,
    /// Where poses come from.
    pub poses: PoseSource,
    /// Seed of depth noise and pose drift.
    pub seed: u64,
    /// Pixels with these labels are ignored (e.g. the robots, the camera operator).
    pub ignore_labels: Vec<u8>,
}

/// Why an image could not be fused.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// The depth source failed.
    #[error(transparent)]
    Depth(#[from] DepthError),
    /// The image does not fit its projection or its pose is not rigid.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// The settings are not valid (the message names the field).
    #[error("{0}")]
    Settings(String),
}

/// What fusing one image did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FusedImage {
    /// The integrator's counts.
    pub stats: IntegrationStats,
    /// The pose the image was fused at (after the pose source).
    pub pose: CameraPose,
    /// Seconds in the depth and pose sources (wall clock).
    pub source_seconds: f64,
    /// Seconds integrating (wall clock).
    pub integrate_seconds: f64,
}

/// The front door: fuses posed images into maps under one [`FusionSettings`], keeping the
/// pose source's state per stream.
pub struct FrameFusion {
    settings: FusionSettings,
    depth: Box<dyn DepthEstimator>,
    drift: BTreeMap<u64, PoseDrift>,
}

impl FrameFusion {
    /// A fusion whose depth source is `settings.depth` (its settings checked).
    pub fn new(settings: FusionSettings) -> Result<Self, FusionError> {
        let depth = settings
            .depth
            .estimator(settings.seed)
            .map_err(FusionError::Settings)?;
        Ok(Self::with_depth_source(settings, depth))
    }

    /// A fusion with another depth source (`settings.depth` is then only descriptive).
    pub fn with_depth_source(settings: FusionSettings, depth: Box<dyn DepthEstimator>) -> Self {
        Self {
            settings,
            depth,
            drift: BTreeMap::new(),
        }
    }

    /// The settings.
    pub fn settings(&self) -> &FusionSettings {
        &self.settings
    }

    /// Fuses `image` (named `key`) into `volume`: depth source, pose source, label mask,
    /// integration, data-parallel over voxel blocks.
    pub fn fuse(
        &mut self,
        volume: &mut TsdfVolume,
        image: &PosedImage<'_>,
        key: FrameKey,
        parallelism: &Parallelism,
    ) -> Result<FusedImage, FusionError> {
        let t0 = Instant::now();
        let pose = match self.settings.poses {
            PoseSource::GroundTruth => image.pose,
            PoseSource::Drift(model) => self
                .drift
                .entry(key.stream)
                .or_insert_with(|| PoseDrift::new(model, self.settings.seed, key.stream))
                .next_pose(&image.pose),
        };
        // The depth source sees the image at the pose the map will use (an estimator that
        // matches frames must triangulate with the poses it is fused at).
        let posed = PosedImage { pose, ..*image };
        let estimated = self.depth.estimate(&posed, key, parallelism)?;
        let ignore = &self.settings.ignore_labels;
        let mask: Option<Vec<bool>> = match image.labels {
            Some(labels) if !ignore.is_empty() => {
                Some(labels.iter().map(|l| !ignore.contains(l)).collect())
            }
            _ => None,
        };
        let t1 = Instant::now();
        let (depth, weight) = match &estimated {
            Some(e) => (e.depth.as_slice(), e.weight.as_deref()),
            None => (image.depth, None),
        };
        let frame = DepthFrame {
            projection: image.projection,
            pose,
            depth,
            colour: image.colour,
            mask: mask.as_deref(),
            weight,
        };
        let stats = integrate(volume, &frame, &self.settings.integration, parallelism)?;
        let t2 = Instant::now();
        Ok(FusedImage {
            stats,
            pose,
            source_seconds: (t1 - t0).as_secs_f64(),
            integrate_seconds: (t2 - t1).as_secs_f64(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::SensorPreset;
    use crate::frame::{Projection, noise_seed};
    use crate::pose_drift::DriftModel;
    use crate::volume::TsdfConfig;
    use glam::DVec3;
    use panofleet_engine::camera::CameraPlacement;

    /// A 32×16 ERP at the origin that sees a sphere of radius 2 m.
    fn sphere_image() -> (Projection, Vec<f32>, Vec<u8>) {
        let projection = Projection::Equirectangular {
            width: 32,
            height: 16,
        };
        let n = projection.pixels();
        let mut labels = vec![0u8; n];
        labels[..32].fill(7);
        (projection, vec![2.0; n], labels)
    }

    fn pose_at(x: f64) -> CameraPose {
        CameraPose::level(&CameraPlacement {
            position: DVec3::new(x, 0.0, 1.2),
            yaw: 0.0,
        })
    }

    fn fused(settings: FusionSettings, keys: &[FrameKey]) -> (u64, Vec<CameraPose>) {
        let (projection, depth, labels) = sphere_image();
        let mut volume = TsdfVolume::new(TsdfConfig {
            voxel_size: 0.1,
            ..TsdfConfig::default()
        })
        .unwrap();
        let mut fusion = FrameFusion::new(settings).unwrap();
        let mut poses = Vec::new();
        for (i, &key) in keys.iter().enumerate() {
            let image = PosedImage {
                projection,
                pose: pose_at(i as f64 * 0.5),
                depth: &depth,
                colour: None,
                labels: Some(&labels),
            };
            let out = fusion
                .fuse(&mut volume, &image, key, &Parallelism::serial())
                .unwrap();
            poses.push(out.pose);
        }
        (volume.content_hash(), poses)
    }

    #[test]
    fn ground_truth_fusion_keeps_the_poses_and_masks_ignored_labels() {
        let keys = [FrameKey {
            stream: 0,
            image: 0,
        }];
        let plain = fused(FusionSettings::default(), &keys);
        assert_eq!(plain.1[0], pose_at(0.0));
        let masked = fused(
            FusionSettings {
                ignore_labels: vec![7],
                ..FusionSettings::default()
            },
            &keys,
        );
        assert_ne!(plain.0, masked.0, "the masked top row changes the map");
    }

    #[test]
    fn noise_and_drift_follow_the_key_not_the_order() {
        let settings = FusionSettings {
            depth: DepthModel::Sensor(SensorPreset::KinectV1),
            poses: PoseSource::Drift(DriftModel {
                yaw_deg_per_sqrt_m: 2.0,
                position_m_per_sqrt_m: 0.05,
            }),
            seed: 5,
            ..FusionSettings::default()
        };
        let key = |stream, image| FrameKey { stream, image };
        let a = fused(settings.clone(), &[key(0, 0), key(0, 1), key(0, 2)]);
        let b = fused(settings.clone(), &[key(0, 0), key(0, 1), key(0, 2)]);
        assert_eq!(a, b, "same keys, same map and poses");
        let c = fused(settings.clone(), &[key(1, 0), key(1, 1), key(1, 2)]);
        assert_ne!(a.0, c.0, "another stream draws other noise");
        assert_ne!(a.1[2], pose_at(1.0), "drift moves the third pose");
        // Two streams drift independently: the second stream's first pose is its truth.
        let d = fused(settings, &[key(0, 0), key(1, 0)]);
        assert_eq!(d.1[1], pose_at(0.5));
        assert_eq!(noise_seed(5, 0), 5 ^ 0x9E37_79B9_7F4A_7C15);
    }
}
