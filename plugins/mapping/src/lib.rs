//! panofleet-mapping: the Map stage of the tick (thesis chapter 3, posed images → 3D map).
//! Every frame the cameras capture in a tick (the capture plugin's [`CaptureOutbox`]) is fused
//! into a TSDF map — one for the whole fleet, or one per robot — as the scene's `mapping`
//! entry says: the ERP frame projected spherically, its perspective views, or both; depth as
//! rendered or through a sensor noise model; true or drifting poses; moving bodies (robots, the
//! camera operator) masked out by their labels. MAPF and reconstruction share one world: the
//! maps are resources next to the agents, filled while the robots move. See docs/mapping.md.
//!
//! | item | responsibility |
//! |---|---|
//! | [`MappingPlugin`] | turns `mapping: (...)` on: [`FleetMaps`], `fuse_captures` (Map) |
//! | [`FleetMaps`] | the TSDF maps by owner, the fusion settings, what was fused ([`MappingStats`]) |
//! | [`fuse_captures`] | the Map-stage system |
//! | [`ground_truth_mesh`] | the scene's static geometry as the mesh a map is evaluated against |
//! | [`reconstruct`] | a whole run behind `panofleet reconstruct`: meshes, metrics, pictures |

pub mod reconstruct;
pub mod spec;

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use bevy_ecs::prelude::*;
use panofleet_capture::{CaptureOutbox, CaptureRig, CapturedFrame, FrameKind};
use panofleet_engine::camera::{CameraId, CameraName};
use panofleet_engine::prelude::*;
use panofleet_reconstruction::SceneSurfaces;
use panofleet_reconstruction::{
    ColouredMesh, FrameFusion, FrameKey, FusionSettings, IntegrationOptions, PosedImage,
    Projection, TsdfConfig, TsdfVolume,
};
use panofleet_render::{CameraPose, RenderedImage, SemanticLabel};
use serde::Serialize;
use spec::{FusedImages, MapSharing, MappingSpec, mapping_spec};

/// The scene's static geometry (what the capture plugin renders, robots and operators left
/// out) as a coloured mesh: the ground truth a map is evaluated against.
pub fn ground_truth_mesh(rig: &CaptureRig) -> ColouredMesh {
    let mut mesh = SceneSurfaces::of_scene(&rig.geometry).mesh(&rig.shader);
    // Scoring reads geometry and colour; the labels stay in the capture's own file.
    mesh.face_labels.clear();
    mesh
}

/// Whose map a frame goes into.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum MapOwner {
    /// The fleet's one shared map.
    Fleet,
    /// The map of the robot with this agent id.
    Agent(u32),
    /// The map of the stand (or orbiting) camera with this camera id.
    Camera(u32),
}

impl MapOwner {
    /// A short name for files: `fleet`, `agent-003`, `camera-001`.
    pub fn file_stem(self) -> String {
        match self {
            MapOwner::Fleet => "fleet".into(),
            MapOwner::Agent(a) => format!("agent-{a:03}"),
            MapOwner::Camera(c) => format!("camera-{c:03}"),
        }
    }
}

/// What the Map stage has fused so far.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MappingStats {
    /// Captures fused (an ERP capture with its views counts once).
    pub captures: u64,
    /// Images fused (ERP frames, views, pinhole frames).
    pub images: u64,
    /// Bytes the carriers would send to the map: 16-bit depth and 8-bit RGB of every fused
    /// image (the cost of streaming frames to a map server).
    pub image_bytes: u64,
    /// Bytes of the voxel blocks the fused images changed (the cost of sending map updates
    /// instead: a block is 8³ voxels of TSDF, weight and colour).
    pub update_bytes: u64,
    /// Images fused in the last tick.
    pub last_tick_images: u32,
    /// Wall time spent fusing, seconds (not deterministic).
    pub seconds: f64,
}

/// Bytes of one voxel block as sent in a map update: 512 × (TSDF f32 + weight f32 + RGB).
pub const BLOCK_UPDATE_BYTES: u64 = 512 * (4 + 4 + 3);

/// The fleet's maps and how frames are fused into them.
#[derive(Resource)]
pub struct FleetMaps {
    /// The volume settings every map uses.
    pub volume: TsdfConfig,
    /// The maps, by owner (created on their first frame).
    pub maps: BTreeMap<MapOwner, TsdfVolume>,
    /// What was fused.
    pub stats: MappingStats,
    /// The front door every image is fused through (camera `k` is stream `k`).
    fusion: FrameFusion,
    sharing: MapSharing,
    images: FusedImages,
    cameras: Option<BTreeSet<u32>>,
}

impl FleetMaps {
    /// The map fused so far for `owner`.
    pub fn map(&self, owner: MapOwner) -> Option<&TsdfVolume> {
        self.maps.get(&owner)
    }

    /// 64-bit hash of every map's content in owner order (determinism checks).
    pub fn content_hash(&self) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for (owner, map) in &self.maps {
            for v in [format!("{owner:?}").len() as u64, map.content_hash()] {
                h ^= v;
                h = h.wrapping_mul(0x0000_0100_0000_01B3);
            }
        }
        h
    }

    /// Whether frames of camera `id` are fused.
    pub fn fuses_camera(&self, id: u32) -> bool {
        self.cameras.as_ref().is_none_or(|c| c.contains(&id))
    }

    /// Which labels are never fused.
    pub fn ignored_labels(&self) -> &[u8] {
        &self.fusion.settings().ignore_labels
    }

    /// How images are fused (integration, depth and pose sources, seed, masked labels).
    pub fn fusion_settings(&self) -> &FusionSettings {
        self.fusion.settings()
    }

    /// The map a capture goes into.
    pub fn owner_of(&self, frame: &CapturedFrame) -> MapOwner {
        match self.sharing {
            MapSharing::Shared => MapOwner::Fleet,
            MapSharing::PerRobot => frame
                .agent
                .map_or(MapOwner::Camera(frame.camera), MapOwner::Agent),
        }
    }
}

/// Turns the scene's `mapping` entry into [`FleetMaps`] and the Map-stage system (nothing
/// when the scene has no `mapping`).
///
/// | system | responsibility |
/// |---|---|
/// | `fuse_captures` | the tick's captured images into the maps (Map) |
#[derive(Default)]
pub struct MappingPlugin;

/// The settings of a scene's `mapping` entry, resolved (label names checked).
pub fn fleet_maps(scene: &Scene) -> Result<Option<FleetMaps>, SceneError> {
    let Some(spec) = mapping_spec(scene)? else {
        return Ok(None);
    };
    Ok(Some(resolve(&spec, scene)?))
}

fn resolve(spec: &MappingSpec, scene: &Scene) -> Result<FleetMaps, SceneError> {
    let mut ignore = Vec::new();
    for (i, name) in spec.ignore_labels.iter().enumerate() {
        let Some(label) = SemanticLabel::ALL
            .iter()
            .find(|l| l.name() == name.as_str())
        else {
            let names: Vec<&str> = SemanticLabel::ALL.iter().map(|l| l.name()).collect();
            return Err(scene.error(
                &format!("mapping.ignore_labels[{i}]"),
                format!("there is no label {name:?}"),
                format!("use some of: {}", names.join(", ")),
            ));
        };
        ignore.push(*label as u8);
    }
    let specs = panofleet_capture::spec::camera_specs(scene)?;
    let cameras = spec.cameras.as_ref().map(|names| {
        specs
            .iter()
            .enumerate()
            .filter(|(k, c)| names.contains(&c.name_or_default(*k)))
            .map(|(k, _)| k as u32)
            .collect()
    });
    Ok(FleetMaps {
        volume: spec.volume(),
        maps: BTreeMap::new(),
        stats: MappingStats::default(),
        fusion: FrameFusion::new(FusionSettings {
            integration: IntegrationOptions {
                max_depth: spec.max_depth,
                carve_free_space: spec.carve,
                ..Default::default()
            },
            depth: spec.depth,
            poses: spec.poses,
            seed: scene.seed,
            ignore_labels: ignore,
        })
        .map_err(|e| {
            scene.error(
                "mapping.depth",
                e.to_string(),
                "see docs/mapping.md for the depth sources' settings",
            )
        })?,
        sharing: spec.maps,
        images: spec.views,
        cameras,
    })
}

impl Plugin for MappingPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let Some(maps) = fleet_maps(sim.scene())? else {
            return Ok(());
        };
        if sim.world().get_resource::<CaptureOutbox>().is_none() {
            return Err(SimError::Plugin {
                plugin: self.name().into(),
                message: "mapping needs the capture plugin (it fuses what the cameras capture); add CapturePlugin before MappingPlugin".into(),
            });
        }
        let mut maps = maps;
        let names = mapping_spec(sim.scene())?.and_then(|m| m.cameras);
        if let Some(names) = names {
            // A name selects that camera, or every camera it expands to (`<name>-<agent>`).
            let world = sim.world_mut();
            let selected = world
                .query::<(&CameraId, &CameraName)>()
                .iter(world)
                .filter(|(_, n)| {
                    names.iter().any(|s| {
                        n.0 == *s
                            || n.0
                                .strip_prefix(s.as_str())
                                .is_some_and(|r| r.starts_with('-'))
                    })
                })
                .map(|(id, _)| id.0)
                .collect();
            maps.cameras = Some(selected);
        }
        sim.insert_resource(maps);
        sim.add_systems(SimSystems::Map, fuse_captures);
        Ok(())
    }

    fn name(&self) -> &str {
        "MappingPlugin"
    }
}

/// One image of a capture, ready to fuse.
struct Image<'a> {
    projection: Projection,
    pose: CameraPose,
    image: &'a RenderedImage,
}

/// The images of `frame` that `images` selects (nothing when it was not rendered).
fn images_of(frame: &CapturedFrame, images: FusedImages) -> Vec<Image<'_>> {
    let mut out = Vec::new();
    match &frame.kind {
        FrameKind::Erp { width, height } => {
            if matches!(images, FusedImages::Erp | FusedImages::Both)
                && let Some(image) = &frame.image
            {
                out.push(Image {
                    projection: Projection::Equirectangular {
                        width: *width,
                        height: *height,
                    },
                    pose: frame.pose,
                    image,
                });
            }
            if matches!(images, FusedImages::Views | FusedImages::Both) {
                for v in &frame.views {
                    if let Some(image) = &v.image {
                        out.push(Image {
                            projection: Projection::Pinhole(v.intrinsics),
                            pose: v.pose,
                            image,
                        });
                    }
                }
            }
        }
        FrameKind::Pinhole(k) => {
            if let Some(image) = &frame.image {
                out.push(Image {
                    projection: Projection::Pinhole(*k),
                    pose: frame.pose,
                    image,
                });
            }
        }
    }
    out
}

/// Map: fuses every image captured in this tick into its owner's map, in capture order
/// (time, then camera id), each image data-parallel over voxel blocks — so the maps are the
/// same for any thread count.
pub fn fuse_captures(
    outbox: Res<CaptureOutbox>,
    parallelism: Res<Parallelism>,
    mut fleet: ResMut<FleetMaps>,
) {
    let t0 = Instant::now();
    let fleet = &mut *fleet;
    fleet.stats.last_tick_images = 0;
    for frame in &outbox.frames {
        if !fleet.fuses_camera(frame.camera) {
            continue;
        }
        let images = images_of(frame, fleet.images);
        if images.is_empty() {
            continue;
        }
        let owner = fleet.owner_of(frame);
        let volume = fleet.volume;
        let map = fleet
            .maps
            .entry(owner)
            .or_insert_with(|| TsdfVolume::new(volume).expect("checked at load"));
        fleet.stats.captures += 1;
        let per_capture = images.len() as u64;
        for (k, img) in images.iter().enumerate() {
            let key = FrameKey {
                stream: frame.camera as u64,
                image: frame.frame as u64 * per_capture + k as u64,
            };
            let image = PosedImage::rendered(img.projection, img.pose, img.image);
            // Rendered frames always fit their projection; a failure would be a bug.
            let fused = fleet
                .fusion
                .fuse(map, &image, key, &parallelism)
                .expect("rendered frames fit their projection");
            let pixels = img.projection.pixels() as u64;
            fleet.stats.images += 1;
            fleet.stats.last_tick_images += 1;
            fleet.stats.image_bytes += pixels * (2 + 3);
            fleet.stats.update_bytes +=
                (fused.stats.band_blocks + fused.stats.carved_blocks) as u64 * BLOCK_UPDATE_BYTES;
        }
    }
    fleet.stats.seconds += t0.elapsed().as_secs_f64();
}
