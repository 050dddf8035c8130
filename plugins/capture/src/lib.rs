//! panofleet-capture: the capture plugin (thesis chapter 3 up to the posed images). It
//! spawns the scene's cameras on their carriers, renders ERP frames (RGB, range, labels) and
//! their perspective views (§3.3.1) or pinhole frames on schedule in the `Sense360` stage,
//! at the continuous pose, with view poses per §3.3.3, and hands them to consumers through
//! [`CaptureOutbox`] (the frames are `panofleet_reconstruction::capture::CapturedFrame`s, and
//! its writer puts them in the formats reconstruction tools read); [`session`] drives a whole
//! capture (`panofleet capture`).
//!
//! | item | responsibility |
//! |---|---|
//! | [`CapturePlugin`] | cameras from the scene, textures, the extruded scene, `capture_frames` |
//! | [`CaptureRig`] | the extruded scene, materials and cached sampling maps |
//! | [`CaptureOutbox`] | the frames captured in the current tick |
//! | [`session`] | run a scene and write everything, with progress and resume |

pub mod session;
pub mod spec;

pub use panofleet_reconstruction::capture::{CapturedFrame, FrameKind, ViewFrame};

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use glam::{DVec2, Vec2};
use panofleet_engine::camera::{
    Camera360, CameraId, CameraName, CameraOperator, CameraPlacement, CaptureSchedule,
    CaptureState, OrbitPath, PerspectiveCamera, ViewSpec,
};
use panofleet_engine::components::Material;
use panofleet_engine::motion::MotionSegment;
use panofleet_engine::prelude::*;
use panofleet_engine::rng::stream;
use panofleet_render::material::surface_of;
use panofleet_render::{
    CameraPose, Footprint, PinholeIntrinsics, RenderContext, SamplingMap, SamplingMapCache,
    SceneGeometry, SemanticLabel, Shader, Solid, Surface, TextureLibrary, render_erp,
    render_pinhole,
};
use rand::Rng;
use spec::{camera_specs, resolve_cameras};

/// Share of the operator's height that is torso (the rest is the head).
const OPERATOR_SHOULDER: f32 = 0.87;

/// The extruded scene, its materials and the cached ERP → view sampling maps.
#[derive(Resource, Clone, Debug)]
pub struct CaptureRig {
    /// The 3D scene (static part rebuilt when obstacles change; bodies set per capture).
    pub geometry: SceneGeometry,
    /// Materials and textures.
    pub shader: Shader,
    /// Sampling maps by (ERP size, view).
    pub maps: SamplingMapCache,
    /// Appearance of the boundary wall (the scene's wall material).
    pub boundary: Surface,
}

impl CaptureRig {
    /// Rebuilds the static geometry from the obstacles.
    pub fn rebuild<'a>(
        &mut self,
        world: &WorldConfig,
        cols: u32,
        obstacles: impl IntoIterator<Item = &'a Obstacle>,
    ) {
        self.geometry =
            SceneGeometry::new(world, cols, obstacles, self.boundary, &self.shader.textures);
    }
}

/// Capture switches set by the driver.
#[derive(Resource, Clone, Debug)]
pub struct CaptureConfig {
    /// Render images (false: only poses and timing, e.g. to plan a capture).
    pub render: bool,
    /// Per camera id: frames with a lower index are not rendered (already on disk when a
    /// capture resumes); their poses are still reported.
    pub skip_below: BTreeMap<u32, u32>,
}

impl Default for CaptureConfig {
    fn default() -> Self {
        Self {
            render: true,
            skip_below: BTreeMap::new(),
        }
    }
}

/// Frames captured during the current tick (cleared when the next tick's captures start);
/// read it in `Map` or `Record`, or after [`Sim::tick`].
#[derive(Resource, Clone, Debug, Default)]
pub struct CaptureOutbox {
    /// The frames, by time then camera id.
    pub frames: Vec<CapturedFrame>,
    /// Wall time spent capturing since the run began, seconds (not deterministic).
    pub seconds: f64,
}

/// Spawns the scene's cameras and captures on schedule.
#[derive(Default)]
pub struct CapturePlugin;

impl Plugin for CapturePlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let scene = sim.scene().clone();
        if camera_specs(&scene)?.is_empty() {
            return Ok(());
        }
        let instance = sim.instance().clone();
        let world_cfg = *sim.world_mut().resource::<WorldConfig>();
        // Against the occupancy grid, which has the obstacles in metres too.
        let grid = sim.world().resource::<OccupancyGrid>().map.clone();
        let setups = resolve_cameras(&scene, instance.agents.starts.len(), &grid, &world_cfg)?;
        let textures = load_textures(&scene)?;
        let mut seed_rng = stream(scene.seed, "render.materials", 0);
        let shader = Shader {
            seed: seed_rng.next_u32(),
            textures,
        };
        let boundary = surface_of(&scene.walls.material, &shader.textures);
        let world = sim.world_mut();
        let obstacles: Vec<Obstacle> = world.query::<&Obstacle>().iter(world).cloned().collect();
        let geometry = SceneGeometry::new(
            &world_cfg,
            instance.map.width(),
            obstacles.iter(),
            boundary,
            &shader.textures,
        );
        let agents: BTreeMap<u32, Entity> = world
            .query::<(Entity, &AgentId)>()
            .iter(world)
            .map(|(e, id)| (id.0, e))
            .collect();
        for setup in &setups {
            let carrier = setup.agent.map(|a| agents[&a]);
            setup.spawn(world, carrier);
        }
        sim.insert_resource(CaptureRig {
            geometry,
            shader,
            maps: SamplingMapCache::default(),
            boundary,
        });
        sim.insert_resource(CaptureConfig::default());
        sim.insert_resource(CaptureOutbox::default());
        sim.add_systems(SimSystems::Sense360, capture_frames);
        Ok(())
    }

    fn name(&self) -> &str {
        "CapturePlugin"
    }
}

/// Loads every image texture the scene names, with errors located at the field.
pub fn load_textures(scene: &Scene) -> Result<TextureLibrary, SceneError> {
    let mut lib = TextureLibrary::default();
    let mut fields: Vec<(String, &Material)> =
        vec![("walls.material".into(), &scene.walls.material)];
    for (i, o) in scene.obstacles.iter().enumerate() {
        let m = match o {
            panofleet_engine::scene::ObstacleSpec::Box { material, .. }
            | panofleet_engine::scene::ObstacleSpec::Circle { material, .. } => material,
        };
        fields.push((format!("obstacles[{i}].material"), m));
    }
    for (field, m) in fields {
        if let Material::Texture(name) = m {
            let path = scene.resolve_path(name);
            lib.load(name, &path).map_err(|e| {
                scene.error(
                    &field,
                    e.to_string(),
                    "point Texture(\"…\") at a PNG or JPEG file, relative to the scene file",
                )
            })?;
        }
    }
    Ok(lib)
}

/// One pending capture.
struct Pending {
    camera: u32,
    entity: Entity,
    frame: u32,
    offset_seconds: f64,
    time_ns: u64,
}

/// `Sense360`: finds the capture instants of every camera in this tick and renders them at
/// the continuous poses of all robots at those instants.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn capture_frames(
    clock: Res<SimClock>,
    config: Res<CaptureConfig>,
    parallelism: Res<Parallelism>,
    world_cfg: Res<WorldConfig>,
    grid: Res<OccupancyGrid>,
    mut rig: ResMut<CaptureRig>,
    mut outbox: ResMut<CaptureOutbox>,
    obstacles: (Query<&Obstacle>, Res<ObstacleEpoch>, Local<Option<u64>>),
    agents: Query<(&AgentId, &MotionSegment, &RobotBody)>,
    mut cameras: Query<(
        Entity,
        &CameraId,
        &CameraName,
        &MountPose,
        &CaptureSchedule,
        &mut CaptureState,
        Option<&MountedOn>,
        Option<&Pose>,
        Option<&Camera360>,
        Option<&PerspectiveCamera>,
        Option<&CameraOperator>,
        Option<&OrbitPath>,
    )>,
) {
    let started = std::time::Instant::now();
    outbox.frames.clear();
    let (all_obstacles, epoch, mut seen) = obstacles;
    if *seen != Some(epoch.0) {
        *seen = Some(epoch.0);
        rig.rebuild(&world_cfg, grid.map.width(), all_obstacles.iter());
    }
    let tick = clock.time_ns.checked_div(clock.tick_ns).unwrap_or(0) as u32;
    // Collect the instants, in camera id order.
    let mut pending: Vec<Pending> = Vec::new();
    let mut order: Vec<_> = cameras.iter_mut().collect();
    order.sort_by_key(|c| c.1.0);
    for (entity, id, _, _, schedule, mut state, mounted, ..) in order {
        let segment = mounted.and_then(|m| agents.get(m.0).ok()).map(|a| a.1);
        let first = state.frames;
        let instants = schedule.instants(&mut state, segment, clock.time_ns, clock.tick_ns);
        for (k, i) in instants.iter().enumerate() {
            pending.push(Pending {
                camera: id.0,
                entity,
                frame: first + k as u32,
                offset_seconds: i.offset_seconds,
                time_ns: i.time_ns,
            });
        }
    }
    pending.sort_by_key(|p| (p.time_ns, p.camera));
    if pending.is_empty() {
        return;
    }
    // Every camera's placement at a given instant, `t` seconds into the tick (operators of
    // all cameras are bodies).
    let tick_start = clock.time_ns as f64 * 1e-9;
    let placement_at = |entity: Entity, t: f64| -> Option<(CameraPlacement, Option<u32>)> {
        let (_, _, _, mount, _, _, mounted, stand, _, _, _, orbit) = cameras.get(entity).ok()?;
        match (mounted, stand, orbit) {
            (Some(m), ..) => {
                let (id, seg, _) = agents.get(m.0).ok()?;
                let s = seg.sample(t);
                Some((
                    CameraPlacement::from_carrier(s.position, s.heading, mount),
                    Some(id.0),
                ))
            }
            (None, Some(p), _) => Some((
                CameraPlacement::from_carrier(p.position.as_dvec2(), p.heading as f64, mount),
                None,
            )),
            (None, None, Some(o)) => {
                let (position, heading) = o.carrier_at(tick_start + t);
                Some((
                    CameraPlacement::from_carrier(position, heading, mount),
                    None,
                ))
            }
            _ => None,
        }
    };
    let mut sorted_agents: Vec<_> = agents.iter().collect();
    sorted_agents.sort_by_key(|a| a.0.0);
    let mut operators: Vec<(Entity, CameraOperator)> = cameras
        .iter()
        .filter_map(|c| c.10.map(|o| (c.0, *o)))
        .collect();
    operators.sort_by_key(|(e, _)| cameras.get(*e).map(|c| c.1.0).unwrap_or(u32::MAX));
    for p in pending {
        let Some((placement, agent)) = placement_at(p.entity, p.offset_seconds) else {
            continue;
        };
        let Ok((_, _, name, _, _, _, _, _, erp, pinhole, _, _)) = cameras.get(p.entity) else {
            continue;
        };
        // Bodies at this instant.
        let mut bodies: Vec<Solid> = sorted_agents
            .iter()
            .map(|(id, seg, body)| {
                let s = seg.sample(p.offset_seconds);
                Solid {
                    footprint: Footprint::Circle {
                        center: s.position.as_vec2(),
                        radius: body.radius,
                    },
                    z0: 0.0,
                    z1: body.height,
                    surface: Surface::RobotShell(id.0),
                    label: SemanticLabel::Robot,
                    key: id.0,
                }
            })
            .collect();
        for (e, op) in &operators {
            if let Some((pl, _)) = placement_at(*e, p.offset_seconds) {
                bodies.extend(operator_bodies(&pl, op));
            }
        }
        let render =
            config.render && p.frame >= config.skip_below.get(&p.camera).copied().unwrap_or(0);
        let CaptureRig {
            geometry,
            shader,
            maps,
            ..
        } = &mut *rig;
        geometry.set_dynamic(bodies);
        let ctx = RenderContext {
            geometry,
            shader,
            parallelism: &parallelism,
        };
        let pose = CameraPose::level(&placement);
        let mut frame = CapturedFrame {
            camera: p.camera,
            camera_name: name.0.clone(),
            frame: p.frame,
            time_ns: p.time_ns,
            tick,
            agent,
            pose,
            kind: FrameKind::Erp {
                width: 0,
                height: 0,
            },
            image: None,
            views: Vec::new(),
        };
        if let Some(cam) = erp {
            frame.kind = FrameKind::Erp {
                width: cam.width,
                height: cam.height,
            };
            let image = render.then(|| render_erp(&ctx, &placement, cam.width, cam.height));
            let plan = maps.plan(cam.width, cam.height, &cam.views);
            let mut images = image
                .as_ref()
                .map(|img| plan.sample(img, &parallelism))
                .map(|v| v.into_iter().map(Some).collect::<Vec<_>>())
                .unwrap_or_else(|| vec![None; cam.views.len()]);
            for (i, v) in cam.views.iter().enumerate() {
                frame.views.push(ViewFrame {
                    name: v.name.clone(),
                    pose: pose.view(v),
                    intrinsics: plan.intrinsics(i),
                    image: images[i].take(),
                });
            }
            frame.image = image;
        } else if let Some(cam) = pinhole {
            match cam.scan {
                None => {
                    let k = PinholeIntrinsics::from_fov(
                        cam.width,
                        cam.height,
                        cam.fov_h as f64,
                        cam.fov_v() as f64,
                    );
                    frame.kind = FrameKind::Pinhole(k);
                    frame.image = render.then(|| render_pinhole(&ctx, &placement, &k));
                }
                Some(scan) => {
                    // A scanning camera is not level, and the renderer traces level columns:
                    // its picture is cut from an ERP rendered at the same spot, at the
                    // camera's own angular resolution.
                    let (yaw, pitch) = scan.at(p.time_ns as f64 * 1e-9);
                    let erp_width = scan_erp_width(cam);
                    let view = ViewSpec {
                        name: name.0.clone(),
                        yaw,
                        pitch,
                        fov_h: cam.fov_h,
                        fov_v: cam.fov_v(),
                        width: cam.width,
                        height: cam.height,
                    };
                    let map = SamplingMap::new(erp_width, erp_width / 2, &view);
                    frame.kind = FrameKind::Pinhole(map.intrinsics);
                    frame.pose = pose.view(&view);
                    frame.image = render.then(|| {
                        let erp = render_erp(&ctx, &placement, map.erp_width, map.erp_height);
                        map.view_of(&erp, &parallelism)
                    });
                }
            }
        }
        outbox.frames.push(frame);
    }
    outbox.seconds += started.elapsed().as_secs_f64();
}

/// The width of the ERP a scanning pinhole camera's pictures are cut from: the camera's own
/// pixels per radian round the full circle (even, at most 8192).
fn scan_erp_width(cam: &PerspectiveCamera) -> u32 {
    let k =
        PinholeIntrinsics::from_fov(cam.width, cam.height, cam.fov_h as f64, cam.fov_v() as f64);
    let width = (k.fx * std::f64::consts::TAU).ceil() as u32;
    (width.div_ceil(2) * 2).clamp(16, 8192)
}

/// The operator's torso and head as vertical cylinders, placed relative to the camera.
pub fn operator_bodies(camera: &CameraPlacement, op: &CameraOperator) -> [Solid; 2] {
    let (s, c) = camera.yaw.sin_cos();
    let off = op.offset.as_dvec2();
    let centre = DVec2::new(
        camera.position.x + c * off.x - s * off.y,
        camera.position.y + s * off.x + c * off.y,
    )
    .as_vec2();
    let shoulder = op.height * OPERATOR_SHOULDER;
    [
        Solid {
            footprint: Footprint::Circle {
                center: centre,
                radius: op.radius,
            },
            z0: 0.0,
            z1: shoulder,
            surface: Surface::Clothes,
            label: SemanticLabel::Operator,
            key: 0x0b0d_1e50,
        },
        Solid {
            footprint: Footprint::Circle {
                center: centre + Vec2::ZERO,
                radius: op.radius * 0.5,
            },
            z0: shoulder,
            z1: op.height,
            surface: Surface::Skin,
            label: SemanticLabel::Operator,
            key: 0x0b0d_1e51,
        },
    ]
}
