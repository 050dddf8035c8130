//! The scene's `cameras: [...]` section, which this plugin owns: each camera's mount, optical
//! centre, kind (ERP with its views, or pinhole), schedule and operator, in degrees and
//! metres; parsed and checked by [`camera_specs`] (errors located in the scene file) and
//! resolved against the map into the [`CameraSetup`]s the capture plugin spawns
//! ([`resolve_cameras`]).
//!
//! Over the usual size on purpose: one section of the scene, every camera field with its check and
//! its resolution against the map; its tests are the scene tests of
//! tests/tests/suite/capture_frames.rs.

use glam::Vec2;
use panofleet_engine::scene::{PluginSection, Scene, SceneError};
use serde::{Deserialize, Serialize};

use panofleet_engine::camera::{
    Camera360, CameraId, CameraName, CameraOperator, CameraScan, CameraSetup, CaptureSchedule,
    OrbitFacing, OrbitPath, PerspectiveCamera, ViewSpec,
};
use panofleet_engine::components::{MountPose, Pose};
use panofleet_engine::grid::GridMap;
use panofleet_engine::limits;
use panofleet_engine::resources::WorldConfig;

/// A camera as written in a scene's `cameras` list.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Name in outputs (default `cam<i>`).
    #[serde(default)]
    pub name: Option<String>,
    /// What carries it: `Agent(3)` or `Stand(x: 2.5, y: 1.5)`.
    pub mount: CameraMount,
    /// Height of the optical centre above the floor, metres.
    #[serde(default = "spec_defaults::height")]
    pub height: f32,
    /// Offset along the carrier's forward axis, metres.
    #[serde(default)]
    pub forward: f32,
    /// Offset along the carrier's left axis, metres.
    #[serde(default)]
    pub left: f32,
    /// Yaw from the carrier's heading, degrees, counter-clockwise (+90 faces left).
    #[serde(default)]
    pub mount_yaw_deg: f32,
    /// The camera itself.
    #[serde(default)]
    pub kind: CameraKindSpec,
    /// When it captures.
    #[serde(default)]
    pub every: ScheduleSpec,
    /// A camera operator standing beside the camera (label `operator`).
    #[serde(default)]
    pub operator: Option<OperatorSpec>,
}

mod spec_defaults {
    pub fn height() -> f32 {
        1.0
    }
    pub fn erp_width() -> u32 {
        1920
    }
    pub fn erp_height() -> u32 {
        960
    }
    pub fn view_size() -> u32 {
        512
    }
    pub fn view_fov() -> f32 {
        90.0
    }
    pub fn phone_fov() -> f32 {
        72.0
    }
    pub fn phone_width() -> u32 {
        640
    }
    pub fn phone_height() -> u32 {
        480
    }
    pub fn operator_distance() -> f32 {
        0.5
    }
    pub fn operator_bearing() -> f32 {
        180.0
    }
    pub fn operator_height() -> f32 {
        1.7
    }
    pub fn operator_radius() -> f32 {
        0.22
    }
}

/// What carries a camera.
#[derive(Clone, Debug, Deserialize, Serialize)]
pub enum CameraMount {
    /// The agent with this index (scene order); the camera moves with it.
    Agent(u32),
    /// One camera like this on every agent, named `<name>-<agent id, 3 digits>` (a fleet
    /// whose size a command chooses, e.g. `panofleet explore --robots 1,2,4`).
    EveryAgent,
    /// A fixed stand (tripod) at (x, y) metres, facing `heading_deg` (counter-clockwise
    /// from +x).
    Stand {
        /// x, metres.
        x: f32,
        /// y, metres.
        y: f32,
        /// Heading, degrees.
        #[serde(default)]
        heading_deg: f32,
    },
    /// Carried counter-clockwise round a circle at constant speed (a camera operator walking a
    /// loop, thesis §3.4).
    Orbit {
        /// Centre x, metres.
        x: f64,
        /// Centre y, metres.
        y: f64,
        /// Radius, metres.
        radius: f64,
        /// Time of one loop, seconds of simulated time.
        period_s: f64,
        /// Where the loop starts: angle from +x, counter-clockwise, degrees.
        #[serde(default)]
        start_deg: f64,
        /// Which way the camera looks.
        #[serde(default)]
        facing: OrbitFacing,
    },
}

/// The kind of camera.
#[derive(Clone, Debug, Deserialize, Serialize)]
pub enum CameraKindSpec {
    /// A 360° camera (ERP frames) and the perspective views cut from them.
    Erp {
        /// ERP width, pixels.
        #[serde(default = "spec_defaults::erp_width")]
        width: u32,
        /// ERP height, pixels.
        #[serde(default = "spec_defaults::erp_height")]
        height: u32,
        /// Which views.
        #[serde(default)]
        views: ViewsSpec,
        /// Side of the square `Four`/`Six` views, pixels.
        #[serde(default = "spec_defaults::view_size")]
        view_size: u32,
        /// Field of view of the `Four`/`Six` views, degrees.
        #[serde(default = "spec_defaults::view_fov")]
        view_fov_deg: f32,
    },
    /// A pinhole camera: level, or scanning (`scan: (yaw_deg: 60, pitch_min_deg: -40,
    /// pitch_max_deg: 30)`: heading and pitch sweep as a person scans with a phone).
    Perspective {
        /// Horizontal field of view, degrees.
        #[serde(default = "spec_defaults::phone_fov")]
        fov_deg: f32,
        /// Width, pixels.
        #[serde(default = "spec_defaults::phone_width")]
        width: u32,
        /// Height, pixels.
        #[serde(default = "spec_defaults::phone_height")]
        height: u32,
        /// The heading and pitch sweep, if it scans.
        #[serde(default)]
        scan: Option<ScanSpec>,
    },
}

/// A hand-held camera's sweep, as written in a scene (see [`CameraScan`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanSpec {
    /// Largest heading offset either way of the carrier's facing, degrees (60).
    pub yaw_deg: f32,
    /// Lowest pitch, degrees (−40: the floor).
    pub pitch_min_deg: f32,
    /// Highest pitch, degrees (30: the upper walls and ceiling).
    pub pitch_max_deg: f32,
    /// Period of the heading swing, seconds (6).
    pub yaw_period_s: f64,
    /// Period of the pitch swing, seconds (4.3).
    pub pitch_period_s: f64,
}

impl Default for ScanSpec {
    fn default() -> Self {
        Self {
            yaw_deg: 60.0,
            pitch_min_deg: -40.0,
            pitch_max_deg: 30.0,
            yaw_period_s: 6.0,
            pitch_period_s: 4.3,
        }
    }
}

impl Default for CameraKindSpec {
    fn default() -> Self {
        CameraKindSpec::Erp {
            width: spec_defaults::erp_width(),
            height: spec_defaults::erp_height(),
            views: ViewsSpec::Four,
            view_size: spec_defaults::view_size(),
            view_fov_deg: spec_defaults::view_fov(),
        }
    }
}

/// Which perspective views are cut from each ERP frame.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
pub enum ViewsSpec {
    /// No views: ERP frames only.
    None,
    /// Front, right, back, left (the thesis).
    #[default]
    Four,
    /// The four plus up and down.
    Six,
    /// Any list.
    Custom(Vec<ViewSpecRon>),
}

/// One custom view in a scene file.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ViewSpecRon {
    /// Name in outputs.
    pub name: String,
    /// Yaw, degrees clockwise from forward (+90 looks right).
    #[serde(default)]
    pub yaw_deg: f32,
    /// Pitch, degrees, positive up.
    #[serde(default)]
    pub pitch_deg: f32,
    /// Horizontal field of view, degrees.
    #[serde(default = "spec_defaults::view_fov")]
    pub fov_deg: f32,
    /// Vertical field of view, degrees (default: square pixels).
    #[serde(default)]
    pub fov_v_deg: Option<f32>,
    /// Width, pixels.
    #[serde(default = "spec_defaults::view_size")]
    pub width: u32,
    /// Height, pixels.
    #[serde(default = "spec_defaults::view_size")]
    pub height: u32,
}

/// When a camera captures, as written in a scene.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
pub enum ScheduleSpec {
    /// Every k ticks.
    Ticks(u32),
    /// Every d metres travelled.
    Metres(f32),
    /// At a frame rate, frames per second of simulated time.
    Hz(f64),
}

impl Default for ScheduleSpec {
    fn default() -> Self {
        ScheduleSpec::Ticks(1)
    }
}

/// A camera operator in a scene file.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorSpec {
    /// Horizontal distance from the camera to the body's axis, metres.
    #[serde(default = "spec_defaults::operator_distance")]
    pub distance: f32,
    /// Direction of the body from the camera's forward axis, degrees counter-clockwise
    /// (180 = behind the camera).
    #[serde(default = "spec_defaults::operator_bearing")]
    pub bearing_deg: f32,
    /// Standing height, metres.
    #[serde(default = "spec_defaults::operator_height")]
    pub height: f32,
    /// Torso radius, metres.
    #[serde(default = "spec_defaults::operator_radius")]
    pub radius: f32,
}

fn positive_size(
    scene: &Scene,
    field: &str,
    w: u32,
    h: u32,
    min: u32,
    max: u32,
) -> Result<(), SceneError> {
    if w < min || h < min || w > max || h > max {
        return Err(scene.error(
            field,
            format!("image size {w}x{h} is outside {min}..={max} pixels per side"),
            "use e.g. width: 1920, height: 960 for an ERP or 640x480 for a perspective camera",
        ));
    }
    Ok(())
}

fn fov_ok(scene: &Scene, field: &str, deg: f32) -> Result<f32, SceneError> {
    if !(deg > 1.0 && deg < 179.0) {
        return Err(scene.error(
            field,
            format!("a pinhole field of view must be in (1, 179) degrees, found {deg}"),
            "use e.g. 90 for cube-map views or 72 for a phone camera",
        ));
    }
    Ok(deg.to_radians())
}

impl CameraSpec {
    /// The camera's name: its own, or `cam{k}` for the `k`-th entry of the list.
    pub fn name_or_default(&self, k: usize) -> String {
        self.name.clone().unwrap_or_else(|| format!("cam{k}"))
    }

    /// Checks everything about camera `i` of `scene` that does not need the map (name, optical
    /// centre, kind, views, schedule, operator) and resolves it; the mount's carrier is left
    /// for [`CameraSpec::resolve`]. Errors point at the field, e.g. `cameras[1].every`.
    fn check(&self, i: usize, scene: &Scene) -> Result<CameraSetup, SceneError> {
        let f = |name: &str| format!("cameras[{i}].{name}");
        let name = self.name_or_default(i);
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(scene.error(
                &f("name"),
                format!("camera name {name:?} is not usable as a folder name"),
                "use letters, digits, '-' and '_' only",
            ));
        }
        if !(self.height > 0.0 && self.height < scene.room_height) {
            return Err(scene.error(
                &f("height"),
                format!(
                    "the camera must be between the floor and the ceiling (0, {}) metres, found {}",
                    scene.room_height, self.height
                ),
                "use e.g. height: 1.0",
            ));
        }
        for (field, v) in [
            ("forward", self.forward),
            ("left", self.left),
            ("mount_yaw_deg", self.mount_yaw_deg),
        ] {
            if !v.is_finite() {
                return Err(scene.error(&f(field), "must be a finite number", "use e.g. 0.0"));
            }
        }
        let (erp, perspective) = match &self.kind {
            CameraKindSpec::Erp {
                width,
                height,
                views,
                view_size,
                view_fov_deg,
            } => {
                positive_size(scene, &f("kind"), *width, *height, 8, 16384)?;
                let views = match views {
                    ViewsSpec::None => Vec::new(),
                    ViewsSpec::Four | ViewsSpec::Six => {
                        positive_size(
                            scene,
                            &f("kind.view_size"),
                            *view_size,
                            *view_size,
                            2,
                            8192,
                        )?;
                        let fov = fov_ok(scene, &f("kind.view_fov_deg"), *view_fov_deg)?;
                        if matches!(views, ViewsSpec::Four) {
                            ViewSpec::four(*view_size, fov)
                        } else {
                            ViewSpec::six(*view_size, fov)
                        }
                    }
                    ViewsSpec::Custom(list) => {
                        let mut out: Vec<ViewSpec> = Vec::new();
                        for (j, v) in list.iter().enumerate() {
                            let vf = |n: &str| format!("cameras[{i}].kind.views[{j}].{n}");
                            if out.iter().any(|o| o.name == v.name)
                                || v.name.is_empty()
                                || !v
                                    .name
                                    .chars()
                                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                            {
                                return Err(scene.error(
                                    &vf("name"),
                                    format!(
                                        "view name {:?} is empty, repeated or not a file name",
                                        v.name
                                    ),
                                    "give every view its own name of letters, digits, '-' or '_'",
                                ));
                            }
                            positive_size(scene, &vf("width"), v.width, v.height, 2, 8192)?;
                            let fov_h = fov_ok(scene, &vf("fov_deg"), v.fov_deg)?;
                            let fov_v = match v.fov_v_deg {
                                Some(d) => fov_ok(scene, &vf("fov_v_deg"), d)?,
                                None => {
                                    let fx = (v.width as f32 - 1.0) / (2.0 * (fov_h / 2.0).tan());
                                    2.0 * ((v.height as f32 - 1.0) / (2.0 * fx)).atan()
                                }
                            };
                            if v.pitch_deg.is_nan()
                                || v.pitch_deg.abs() > 90.0
                                || !v.yaw_deg.is_finite()
                            {
                                return Err(scene.error(
                                    &vf("pitch_deg"),
                                    "yaw must be finite and pitch within [-90, 90] degrees",
                                    "use e.g. yaw_deg: 90, pitch_deg: 0",
                                ));
                            }
                            out.push(ViewSpec {
                                name: v.name.clone(),
                                yaw: v.yaw_deg.to_radians(),
                                pitch: v.pitch_deg.to_radians(),
                                fov_h,
                                fov_v,
                                width: v.width,
                                height: v.height,
                            });
                        }
                        out
                    }
                };
                (
                    Some(Camera360 {
                        width: *width,
                        height: *height,
                        views,
                    }),
                    None,
                )
            }
            CameraKindSpec::Perspective {
                fov_deg,
                width,
                height,
                scan,
            } => {
                positive_size(scene, &f("kind"), *width, *height, 2, 16384)?;
                let fov_h = fov_ok(scene, &f("kind.fov_deg"), *fov_deg)?;
                let scan = match scan {
                    None => None,
                    Some(s) => {
                        let ok = s.yaw_deg.is_finite()
                            && (0.0..=180.0).contains(&s.yaw_deg)
                            && s.pitch_min_deg >= -90.0
                            && s.pitch_min_deg <= s.pitch_max_deg
                            && s.pitch_max_deg <= 90.0;
                        if !ok {
                            return Err(scene.error(
                                &f("kind.scan"),
                                format!(
                                    "the sweep needs yaw_deg in [0, 180] and −90 ≤ pitch_min_deg ≤ pitch_max_deg ≤ 90, found yaw_deg {}, pitch {}…{}",
                                    s.yaw_deg, s.pitch_min_deg, s.pitch_max_deg
                                ),
                                "use e.g. scan: (yaw_deg: 60, pitch_min_deg: -40, pitch_max_deg: 30)",
                            ));
                        }
                        for (name, v) in [
                            ("yaw_period_s", s.yaw_period_s),
                            ("pitch_period_s", s.pitch_period_s),
                        ] {
                            if !(v > 0.0 && v.is_finite()) {
                                return Err(scene.error(
                                    &f(&format!("kind.scan.{name}")),
                                    format!("a sweep period must be positive seconds, found {v}"),
                                    "use e.g. yaw_period_s: 6, pitch_period_s: 4.3",
                                ));
                            }
                        }
                        Some(CameraScan {
                            yaw_amplitude: s.yaw_deg.to_radians(),
                            pitch_min: s.pitch_min_deg.to_radians(),
                            pitch_max: s.pitch_max_deg.to_radians(),
                            yaw_period_s: s.yaw_period_s,
                            pitch_period_s: s.pitch_period_s,
                        })
                    }
                };
                (
                    None,
                    Some(PerspectiveCamera {
                        fov_h,
                        width: *width,
                        height: *height,
                        scan,
                    }),
                )
            }
        };
        let schedule = match self.every {
            ScheduleSpec::Ticks(k) if k >= 1 => CaptureSchedule::EveryTicks(k),
            ScheduleSpec::Metres(d) if d > 0.0 && d.is_finite() => {
                if matches!(self.mount, CameraMount::Stand { .. }) {
                    return Err(scene.error(
                        &f("every"),
                        "a camera on a stand never moves, so Metres(…) would capture once",
                        "use every: Ticks(1) or Hz(…) for a stand",
                    ));
                }
                if matches!(self.mount, CameraMount::Orbit { .. }) {
                    return Err(scene.error(
                        &f("every"),
                        "an orbit moves at constant speed: give its frame rate instead of a distance",
                        "use every: Hz(…) (frames per loop = rate × period_s) or Ticks(k)",
                    ));
                }
                CaptureSchedule::EveryMetres(d)
            }
            ScheduleSpec::Hz(hz) if hz > limits::CAPTURE_HZ && hz.is_finite() => {
                return Err(scene.error(
                    &f("every"),
                    format!(
                        "Hz({hz}) is more than the limit of {} frames a second",
                        limits::CAPTURE_HZ
                    ),
                    "use a video rate such as Hz(30.0)",
                ));
            }
            ScheduleSpec::Hz(hz) if hz > 0.0 && hz.is_finite() => CaptureSchedule::FrameRate(hz),
            _ => {
                return Err(scene.error(
                    &f("every"),
                    "the schedule needs a positive count, distance or rate",
                    "use Ticks(1), Metres(0.5) or Hz(30.0)",
                ));
            }
        };
        let operator = match self.operator {
            None => None,
            Some(o) => {
                if !(o.distance > o.radius
                    && o.radius > 0.0
                    && o.height > 0.0
                    && o.bearing_deg.is_finite())
                {
                    return Err(scene.error(
                        &f("operator"),
                        "the operator needs radius > 0, height > 0 and distance > radius (the camera must stay outside the body)",
                        "use e.g. operator: Some((distance: 0.5, bearing_deg: 180, height: 1.7, radius: 0.22))",
                    ));
                }
                let b = o.bearing_deg.to_radians();
                Some(CameraOperator {
                    offset: Vec2::new(b.cos(), b.sin()) * o.distance,
                    height: o.height,
                    radius: o.radius,
                })
            }
        };
        Ok(CameraSetup {
            id: CameraId(i as u32),
            name: CameraName(name),
            agent: None,
            stand: None,
            orbit: None,
            mount: MountPose {
                offset: glam::Vec3::new(self.forward, self.left, self.height),
                yaw: self.mount_yaw_deg.to_radians(),
            },
            erp,
            perspective,
            schedule,
            operator,
        })
    }

    /// Resolves and checks camera `i` of `scene` with `agents` agents on `map`: the checks of
    /// loading, then the carrier (an existing agent, or a stand on a free cell of the map).
    pub fn resolve(
        &self,
        i: usize,
        scene: &Scene,
        agents: usize,
        map: &GridMap,
        world: &WorldConfig,
    ) -> Result<CameraSetup, SceneError> {
        let f = |name: &str| format!("cameras[{i}].{name}");
        let mut setup = self.check(i, scene)?;
        let (agent, stand, orbit) = match self.mount {
            CameraMount::Agent(a) => {
                if a as usize >= agents {
                    return Err(scene.error(
                        &f("mount"),
                        format!("agent {a} does not exist (the scene has {agents} agents)"),
                        format!("use Agent(0) … Agent({})", agents.saturating_sub(1)),
                    ));
                }
                (Some(a), None, None)
            }
            // Expanded into one Agent camera per agent by `resolve_cameras`.
            CameraMount::EveryAgent => (None, None, None),
            CameraMount::Stand { x, y, heading_deg } => {
                let p = Vec2::new(x, y);
                let cell = world.cell_at(p);
                if !map.contains(cell) || !x.is_finite() || !y.is_finite() {
                    return Err(scene.error(
                        &f("mount"),
                        format!("the stand at ({x}, {y}) m is outside the map"),
                        format!(
                            "use 0 ≤ x < {} and 0 ≤ y < {} (metres)",
                            map.width() as f32 * world.cell_size,
                            map.height() as f32 * world.cell_size
                        ),
                    ));
                }
                if map.is_blocked(cell) {
                    return Err(scene.error(
                        &f("mount"),
                        format!("the stand at ({x}, {y}) m is inside the blocked cell {cell}"),
                        "move it onto a free cell",
                    ));
                }
                (
                    None,
                    Some(Pose {
                        position: p,
                        heading: heading_deg.to_radians(),
                    }),
                    None,
                )
            }
            CameraMount::Orbit {
                x,
                y,
                radius,
                period_s,
                start_deg,
                facing,
            } => {
                let orbit = OrbitPath {
                    center: glam::DVec2::new(x, y),
                    radius,
                    period_seconds: period_s,
                    start: start_deg.to_radians(),
                    facing,
                };
                check_orbit(scene, &f("mount"), &orbit, map, world)?;
                (None, None, Some(orbit))
            }
        };
        setup.agent = agent;
        setup.stand = stand;
        setup.orbit = orbit;
        Ok(setup)
    }
}

/// Checks that an orbit is a real circle whose every point lies on a free cell of `map`.
fn check_orbit(
    scene: &Scene,
    field: &str,
    orbit: &OrbitPath,
    map: &GridMap,
    world: &WorldConfig,
) -> Result<(), SceneError> {
    let finite = [orbit.center.x, orbit.center.y, orbit.start]
        .iter()
        .all(|v| v.is_finite());
    if !(finite && orbit.radius > 0.0 && orbit.radius <= 1e4) {
        return Err(scene.error(
            field,
            "an orbit needs a finite centre and start and a radius in (0, 10000] metres",
            "use e.g. Orbit(x: 2.4, y: 3.6, radius: 1.6, period_s: 60)",
        ));
    }
    if !(orbit.period_seconds > 0.0 && orbit.period_seconds <= 1e7) {
        return Err(scene.error(
            field,
            format!(
                "the loop time must be in (0, 10000000] seconds, found {}",
                orbit.period_seconds
            ),
            "use e.g. period_s: 60",
        ));
    }
    // Points along the loop at most a quarter cell apart.
    let steps = ((std::f64::consts::TAU * orbit.radius / (world.cell_size as f64 / 4.0)).ceil()
        as usize)
        .clamp(16, 100_000);
    for k in 0..steps {
        let (p, _) = orbit.carrier_at(orbit.period_seconds * k as f64 / steps as f64);
        let cell = world.cell_at(p.as_vec2());
        if !map.contains(cell) || map.is_blocked(cell) {
            let what = if map.contains(cell) {
                format!("crosses the blocked cell {cell}")
            } else {
                "leaves the map".to_string()
            };
            return Err(scene.error(
                field,
                format!(
                    "the orbit {what} at ({:.2}, {:.2}) m (the camera's carrier walks through it)",
                    p.x, p.y
                ),
                "move the centre or shrink the radius so the whole circle stays on free cells",
            ));
        }
    }
    Ok(())
}

/// The scene's cameras, parsed and checked where the map is not needed (sizes, fields of
/// view, schedules and their frame counts, operators, that no two share a name).
pub fn camera_specs(scene: &Scene) -> Result<Vec<CameraSpec>, SceneError> {
    let Some(section) = &scene.cameras else {
        return Ok(Vec::new());
    };
    let specs: Vec<CameraSpec> = section.parse(scene, "cameras")?;
    check_cameras(scene, &specs)?;
    Ok(specs)
}

/// The section that holds `specs` (for a scene whose cameras are changed in code).
pub fn cameras_section(specs: &[CameraSpec]) -> PluginSection {
    PluginSection::of(&specs)
}

fn check_cameras(scene: &Scene, specs: &[CameraSpec]) -> Result<(), SceneError> {
    let mut names: Vec<CameraName> = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let setup = spec.check(i, scene)?;
        let episode_s = scene.max_steps as f64 * scene.tick_seconds;
        let frames = match setup.schedule {
            CaptureSchedule::EveryTicks(k) => scene.max_steps as f64 / k as f64 + 1.0,
            CaptureSchedule::FrameRate(hz) => hz * episode_s + 1.0,
            // At most one cell a tick: one capture per `d` metres of it.
            CaptureSchedule::EveryMetres(d) => {
                scene.max_steps as f64 * (scene.cell_size as f64 / d as f64).ceil() + 1.0
            }
        };
        if frames > limits::FRAMES_PER_CAMERA as f64 {
            return Err(scene.error(
                &format!("cameras[{i}].every"),
                format!(
                    "the camera would capture up to {frames:.0} frames in the episode ({} ticks of {} s), more than the limit of {} a camera",
                    scene.max_steps,
                    scene.tick_seconds,
                    limits::FRAMES_PER_CAMERA
                ),
                "capture less often (a larger Ticks(k), Metres(d) or a lower Hz) or shorten max_steps",
            ));
        }
        if let Some(j) = names.iter().position(|n| *n == setup.name) {
            return Err(scene.error(
                &format!("cameras[{i}].name"),
                format!("cameras {j} and {i} are both named {:?}", setup.name.0),
                "give every camera its own name",
            ));
        }
        names.push(setup.name);
    }
    Ok(())
}

/// Resolves every camera of a scene, rejecting duplicate names.
pub fn resolve_cameras(
    scene: &Scene,
    agents: usize,
    map: &GridMap,
    world: &WorldConfig,
) -> Result<Vec<CameraSetup>, SceneError> {
    let mut out: Vec<CameraSetup> = Vec::new();
    for (i, spec) in camera_specs(scene)?.iter().enumerate() {
        let mut push = |mut setup: CameraSetup| {
            if let Some(j) = out.iter().position(|o| o.name == setup.name) {
                return Err(scene.error(
                    &format!("cameras[{i}].name"),
                    format!("cameras {j} and {i} are both named {:?}", setup.name.0),
                    "give every camera its own name",
                ));
            }
            // Ids are positions in the expanded list (one per camera entity).
            setup.id = CameraId(out.len() as u32);
            out.push(setup);
            Ok(())
        };
        if matches!(spec.mount, CameraMount::EveryAgent) {
            let base = spec.name_or_default(i);
            for a in 0..agents as u32 {
                let one = CameraSpec {
                    name: Some(format!("{base}-{a:03}")),
                    mount: CameraMount::Agent(a),
                    ..spec.clone()
                };
                push(one.resolve(i, scene, agents, map, world)?)?;
            }
        } else {
            push(spec.resolve(i, scene, agents, map, world)?)?;
        }
    }
    Ok(out)
}
