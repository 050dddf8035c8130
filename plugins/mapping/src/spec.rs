//! The scene's `mapping: (...)` section, which this plugin owns: the TSDF volume (voxel size,
//! truncation), where depth and poses come from (ground truth, a sensor noise model, pose
//! drift), which images of a 360° camera are fused, whether the fleet shares one map,
//! free-space carving and the labels never fused; parsed and checked by [`mapping_spec`] when
//! the plugin builds, with errors located in the scene file.

use panofleet_capture::spec::camera_specs;
use panofleet_engine::scene::{Scene, SceneError};
use panofleet_reconstruction::{DepthModel, PoseSource, TsdfConfig, VolumeError};
use serde::{Deserialize, Serialize};

/// A scene's `mapping` entry; every field has a default, so `mapping: ()` turns mapping on.
///
/// ```ron
/// mapping: (voxel: 0.04, depth: Sensor(KinectV1), views: Erp, maps: Shared, carve: true)
/// ```
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MappingSpec {
    /// Voxel side, metres (0.04; 0.02 and 0.05 are the study's other sizes).
    pub voxel: f32,
    /// Truncation distance, voxels (3).
    pub truncation_voxels: f32,
    /// Where depth comes from: `GroundTruth`, `Sensor(KinectV1)` or `Stereo(...)` (depth from
    /// colour by multi-view stereo; the library's depth sources, seeded per frame by the
    /// fusion front door's rule).
    pub depth: DepthModel,
    /// Where camera poses come from: `GroundTruth` or `Drift(yaw_deg_per_sqrt_m: …,
    /// position_m_per_sqrt_m: …)` (a random walk per metre travelled, seeded per camera).
    pub poses: PoseSource,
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

impl MappingSpec {
    /// The TSDF volume these settings describe.
    pub fn volume(&self) -> TsdfConfig {
        TsdfConfig {
            voxel_size: self.voxel,
            truncation_voxels: self.truncation_voxels,
            max_weight: None,
        }
    }
}

impl Default for MappingSpec {
    fn default() -> Self {
        Self {
            voxel: 0.04,
            truncation_voxels: 3.0,
            depth: DepthModel::GroundTruth,
            poses: PoseSource::GroundTruth,
            views: FusedImages::Erp,
            maps: MapSharing::Shared,
            carve: false,
            max_depth: 10.0,
            ignore_labels: vec!["robot".into(), "operator".into()],
            cameras: None,
        }
    }
}

/// Which images of a 360° camera are fused.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
pub enum MapSharing {
    /// Every camera's frames go into one map.
    #[default]
    Shared,
    /// Each robot (and each stand camera) fills its own map.
    PerRobot,
}

/// The scene's `mapping` section parsed and checked (sizes, depths, drift, camera names), or
/// `None` when the scene does not map.
pub fn mapping_spec(scene: &Scene) -> Result<Option<MappingSpec>, SceneError> {
    let Some(section) = &scene.mapping else {
        return Ok(None);
    };
    let m: MappingSpec = section.parse(scene, "mapping")?;
    check(scene, &m)?;
    Ok(Some(m))
}

/// The checks of a parsed `mapping` section against its scene.
fn check(scene: &Scene, m: &MappingSpec) -> Result<(), SceneError> {
    let cameras = camera_specs(scene)?;
    // The volume's bounds are the library's (one home: `fuse` applies the same).
    match m.volume().validate() {
        Err(e @ VolumeError::VoxelSize(_)) => {
            return Err(scene.error(
                "mapping.voxel",
                e.to_string(),
                "use e.g. voxel: 0.04 (4 cm), 0.02 or 0.05",
            ));
        }
        Err(e) => {
            return Err(scene.error(
                "mapping.truncation_voxels",
                e.to_string(),
                "use e.g. truncation_voxels: 3",
            ));
        }
        Ok(()) => {}
    }
    if !(m.max_depth >= 0.2 && m.max_depth <= 100.0) {
        return Err(scene.error(
            "mapping.max_depth",
            format!(
                "max_depth must be between 0.2 and 100 metres (nearer, the robot's cameras see nothing but its own body), found {}",
                m.max_depth
            ),
            "use e.g. max_depth: 10.0",
        ));
    }
    if let Err(message) = m.depth.validate() {
        return Err(scene.error(
            "mapping.depth",
            message,
            "use e.g. depth: Stereo() (the defaults) or Stereo(downsample: 4, hypotheses: 64); see docs/mapping.md",
        ));
    }
    if let PoseSource::Drift(d) = m.poses
        && let Err(message) = d.validate()
    {
        return Err(scene.error(
            "mapping.poses",
            message,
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
            let known = cameras
                .iter()
                .enumerate()
                .any(|(k, c)| c.name_or_default(k) == *name);
            if !known {
                return Err(scene.error(
                    &format!("mapping.cameras[{i}]"),
                    format!("the scene has no camera named {name:?}"),
                    "use a name from the scene's `cameras` (default names are cam0, cam1, …)",
                ));
            }
        }
    }
    if cameras.is_empty() {
        return Err(scene.error(
            "mapping",
            "mapping is on but the scene has no cameras to take frames",
            "add e.g. `cameras: [(mount: Agent(0), every: Metres(0.5))]` (see docs/capture.md)",
        ));
    }
    Ok(())
}
