//! The scene-file form of mapping (`mapping: (...)`): the TSDF volume (voxel size, truncation),
//! where depth and poses come from (ground truth, a sensor noise model, pose drift), which
//! images of a 360° camera are fused, whether the fleet shares one map, free-space carving and
//! the labels never fused; checked when the scene loads ([`validate_mapping`]). The mapping
//! plugin (plugins/mapping) turns it into the Map stage.

use serde::Deserialize;

use super::{Scene, SceneError};

/// A scene's `mapping` entry; every field has a default, so `mapping: ()` turns mapping on.
///
/// ```ron
/// mapping: (voxel: 0.04, depth: Sensor(KinectV1), views: Erp, maps: Shared, carve: true)
/// ```
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MappingSpec {
    /// Voxel side, metres (0.04; 0.02 and 0.05 are the study's other sizes).
    pub voxel: f32,
    /// Truncation distance, voxels (3).
    pub truncation_voxels: f32,
    /// Where depth comes from.
    pub depth: DepthSpec,
    /// Where camera poses come from.
    pub poses: PoseSpec,
    /// Which images of a 360° camera are fused (pinhole cameras always fuse their frames).
    pub views: FusedImages,
    /// One map for the fleet, or one per carrier.
    pub maps: MapSharing,
    /// Carve free space along every ray (removes what was seen once and is gone later).
    pub carve: bool,
    /// Depths beyond this are ignored, metres (10).
    pub max_depth: f32,
    /// Pixels of these labels are never fused (`robot`, `operator` by default: bodies that
    /// move are not part of the building).
    pub ignore_labels: Vec<String>,
    /// Cameras whose frames are fused, by name (default: every camera).
    pub cameras: Option<Vec<String>>,
}

impl Default for MappingSpec {
    fn default() -> Self {
        Self {
            voxel: 0.04,
            truncation_voxels: 3.0,
            depth: DepthSpec::GroundTruth,
            poses: PoseSpec::GroundTruth,
            views: FusedImages::Erp,
            maps: MapSharing::Shared,
            carve: false,
            max_depth: 10.0,
            ignore_labels: vec!["robot".into(), "operator".into()],
            cameras: None,
        }
    }
}

/// Where the fused depth comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
pub enum DepthSpec {
    /// The renderer's depth as it is.
    #[default]
    GroundTruth,
    /// The renderer's depth with a published sensor noise model applied (seeded per frame).
    Sensor(DepthSensor),
}

/// A depth sensor with a published noise model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub enum DepthSensor {
    /// Microsoft Kinect v1: axial σ(z) = 0.0012 + 0.0019 (z − 0.4)² m, lateral noise,
    /// disparity quantisation, dropout at grazing angles (Nguyen, Izadi & Lovell 2012).
    KinectV1,
}

/// Where the camera poses of fused frames come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
pub enum PoseSpec {
    /// The true poses.
    #[default]
    GroundTruth,
    /// The true poses with a random walk in yaw and position per metre travelled (seeded per
    /// camera), anchored at each camera's first frame.
    Drift {
        /// Yaw error σ per √metre travelled, degrees.
        yaw_deg_per_sqrt_m: f64,
        /// Position error σ per √metre travelled, metres.
        position_m_per_sqrt_m: f64,
    },
}

/// Which images of a 360° camera are fused.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
pub enum FusedImages {
    /// The equirectangular frame itself, projected spherically (no cube conversion).
    #[default]
    Erp,
    /// The perspective views cut from it (the camera's `views`).
    Views,
    /// Both.
    Both,
}

/// Whether the fleet shares one map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
pub enum MapSharing {
    /// Every camera's frames go into one map.
    #[default]
    Shared,
    /// Each robot (and each stand camera) fills its own map.
    PerRobot,
}

/// Checks the scene's `mapping` entry (if any): sizes, depths, drift, camera names.
pub fn validate_mapping(scene: &Scene) -> Result<(), SceneError> {
    let Some(m) = &scene.mapping else {
        return Ok(());
    };
    if !(m.voxel >= 0.005 && m.voxel <= 1.0) {
        return Err(scene.error(
            "mapping.voxel",
            format!(
                "the voxel side must be between 0.005 and 1 metre, found {}",
                m.voxel
            ),
            "use e.g. voxel: 0.04 (4 cm), 0.02 or 0.05",
        ));
    }
    if !(m.truncation_voxels >= 1.0 && m.truncation_voxels <= 20.0) {
        return Err(scene.error(
            "mapping.truncation_voxels",
            format!(
                "the truncation must be between 1 and 20 voxels, found {}",
                m.truncation_voxels
            ),
            "use e.g. truncation_voxels: 3",
        ));
    }
    if !(m.max_depth > 0.0 && m.max_depth.is_finite()) {
        return Err(scene.error(
            "mapping.max_depth",
            format!(
                "max_depth must be a positive number of metres, found {}",
                m.max_depth
            ),
            "use e.g. max_depth: 10.0",
        ));
    }
    if let PoseSpec::Drift {
        yaw_deg_per_sqrt_m,
        position_m_per_sqrt_m,
    } = m.poses
        && !(yaw_deg_per_sqrt_m >= 0.0
            && yaw_deg_per_sqrt_m.is_finite()
            && position_m_per_sqrt_m >= 0.0
            && position_m_per_sqrt_m.is_finite())
    {
        return Err(scene.error(
            "mapping.poses",
            "drift rates must be finite numbers ≥ 0",
            "use e.g. poses: Drift(yaw_deg_per_sqrt_m: 1.0, position_m_per_sqrt_m: 0.01)",
        ));
    }
    if let Some(names) = &m.cameras {
        if names.is_empty() {
            return Err(scene.error(
                "mapping.cameras",
                "the camera list is empty, so nothing would be fused",
                "name at least one camera, or drop `cameras` to fuse every camera",
            ));
        }
        for (i, name) in names.iter().enumerate() {
            let known = scene
                .cameras
                .iter()
                .enumerate()
                .any(|(k, c)| c.name.clone().unwrap_or_else(|| format!("cam{k}")) == *name);
            if !known {
                return Err(scene.error(
                    &format!("mapping.cameras[{i}]"),
                    format!("the scene has no camera named {name:?}"),
                    "use a name from the scene's `cameras` (default names are cam0, cam1, …)",
                ));
            }
        }
    }
    if scene.cameras.is_empty() {
        return Err(scene.error(
            "mapping",
            "mapping is on but the scene has no cameras to take frames",
            "add e.g. `cameras: [(mount: Agent(0), every: Metres(0.5))]` (see docs/capture.md)",
        ));
    }
    Ok(())
}
