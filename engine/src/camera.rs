//! Cameras: the `Camera360` (equirectangular, thesis §3.3.1) and `PerspectiveCamera`
//! components, their perspective views, the scene-file form of a camera, and the capture
//! schedule (every k ticks, every d metres travelled, or at a frame rate) solved exactly on
//! the continuous minimum-jerk trajectory.
//!
//! Angles inside the engine are radians. Scene files write degrees (`*_deg`). A camera's
//! mount yaw follows the engine's headings (counter-clockwise, +90° faces the carrier's
//! left); a perspective view's yaw follows the thesis and py360convert (clockwise, +90° is
//! the view named `right`).

use bevy_ecs::prelude::*;
use glam::Vec2;
use serde::Deserialize;

use crate::components::{MountPose, MountedOn, Pose};
use crate::grid::GridMap;
use crate::motion::{MotionSegment, min_jerk};
use crate::resources::WorldConfig;
use crate::scene::{Scene, SceneError};

/// A 360° camera producing equirectangular (ERP) frames: longitude spans the width
/// (−180°…180°, the centre column looks forward), latitude the height (+90° at row 0).
#[derive(Component, Clone, Debug, PartialEq)]
pub struct Camera360 {
    /// ERP width, pixels (2 × height for square pixels).
    pub width: u32,
    /// ERP height, pixels.
    pub height: u32,
    /// Perspective views cut from each ERP frame (thesis §3.3.1; the four horizontal views by
    /// default).
    pub views: Vec<ViewSpec>,
}

impl Default for Camera360 {
    fn default() -> Self {
        Self {
            width: 1920,
            height: 960,
            views: ViewSpec::four(512, 90f32.to_radians()),
        }
    }
}

/// A level pinhole camera with square pixels and the principal point at the image centre.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct PerspectiveCamera {
    /// Horizontal field of view, radians (72° like the thesis's phone camera by default).
    pub fov_h: f32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl Default for PerspectiveCamera {
    fn default() -> Self {
        Self {
            fov_h: 72f32.to_radians(),
            width: 640,
            height: 480,
        }
    }
}

impl PerspectiveCamera {
    /// The vertical field of view implied by square pixels, radians.
    pub fn fov_v(&self) -> f32 {
        let fx = (self.width as f32 - 1.0) / (2.0 * (self.fov_h / 2.0).tan());
        2.0 * ((self.height as f32 - 1.0) / (2.0 * fx)).atan()
    }
}

/// One perspective view cut from an ERP frame: a tangent-plane grid of the view's field of
/// view, rotated by pitch then yaw (thesis eqs. 3.1–3.8; py360convert's `e2p`).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewSpec {
    /// Name used in outputs (`front`, `right`, …).
    pub name: String,
    /// Yaw from the ERP's forward direction, radians, clockwise (+π/2 looks right).
    pub yaw: f32,
    /// Pitch, radians, positive up (+π/2 is the cube map's up face).
    pub pitch: f32,
    /// Horizontal field of view, radians.
    pub fov_h: f32,
    /// Vertical field of view, radians.
    pub fov_v: f32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl ViewSpec {
    /// A square view of `size` pixels and field of view `fov` (radians) in both directions.
    pub fn square(name: &str, yaw: f32, pitch: f32, size: u32, fov: f32) -> Self {
        Self {
            name: name.to_string(),
            yaw,
            pitch,
            fov_h: fov,
            fov_v: fov,
            width: size,
            height: size,
        }
    }

    /// The thesis's four horizontal views: front, right, back, left (yaw 0/90/180/270°).
    pub fn four(size: u32, fov: f32) -> Vec<Self> {
        use std::f32::consts::{FRAC_PI_2, PI};
        vec![
            Self::square("front", 0.0, 0.0, size, fov),
            Self::square("right", FRAC_PI_2, 0.0, size, fov),
            Self::square("back", PI, 0.0, size, fov),
            Self::square("left", -FRAC_PI_2, 0.0, size, fov),
        ]
    }

    /// The four horizontal views plus the top and bottom views (a full cube map at 90°).
    pub fn six(size: u32, fov: f32) -> Vec<Self> {
        use std::f32::consts::FRAC_PI_2;
        let mut v = Self::four(size, fov);
        v.push(Self::square("up", 0.0, FRAC_PI_2, size, fov));
        v.push(Self::square("down", 0.0, -FRAC_PI_2, size, fov));
        v
    }
}

/// Stable index of a camera: its position in the scene's `cameras` list.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CameraId(pub u32);

/// A camera's name in outputs (folder names, manifests).
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct CameraName(pub String);

/// A person-sized body at a fixed offset from the camera (the thesis's camera operator,
/// §3.4.3), rendered with the label `operator`.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct CameraOperator {
    /// Centre of the body relative to the camera, in the camera's horizontal frame
    /// (x forward, y left), metres.
    pub offset: Vec2,
    /// Standing height, metres.
    pub height: f32,
    /// Torso radius, metres.
    pub radius: f32,
}

/// When a camera captures.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub enum CaptureSchedule {
    /// At the start of every k-th tick (tick 0, k, 2k, …).
    EveryTicks(u32),
    /// At the start, then each time the carrier has travelled this many metres since the
    /// last capture (exact instants on the continuous trajectory).
    EveryMetres(f32),
    /// At simulated times j / rate, j = 0, 1, … (a video stream), frames per second.
    FrameRate(f64),
}

/// Book-keeping of a camera's schedule.
#[derive(Component, Clone, Copy, Debug, PartialEq, Default)]
pub struct CaptureState {
    /// Frames captured so far (the next frame's index).
    pub frames: u32,
    /// Metres travelled since the last capture.
    pub travelled: f64,
}

/// One capture instant inside a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaptureInstant {
    /// Seconds after the tick's start.
    pub offset_seconds: f64,
    /// Simulated time, nanoseconds.
    pub time_ns: u64,
}

impl CaptureSchedule {
    /// The capture instants within the tick `[tick_start_ns, tick_start_ns + tick_ns)` for a
    /// carrier moving along `segment` (`None`: the camera stands still). Advances `state`.
    pub fn instants(
        &self,
        state: &mut CaptureState,
        segment: Option<&MotionSegment>,
        tick_start_ns: u64,
        tick_ns: u64,
    ) -> Vec<CaptureInstant> {
        let at = |offset_ns: u64| CaptureInstant {
            offset_seconds: offset_ns as f64 * 1e-9,
            time_ns: tick_start_ns + offset_ns,
        };
        let mut out = Vec::new();
        match *self {
            CaptureSchedule::EveryTicks(k) => {
                let tick = tick_start_ns.checked_div(tick_ns).unwrap_or(0);
                if tick.is_multiple_of(k.max(1) as u64) {
                    out.push(at(0));
                }
            }
            CaptureSchedule::FrameRate(hz) => loop {
                let t = (state.frames as f64 * 1e9 / hz).round() as u64;
                if t >= tick_start_ns + tick_ns {
                    break;
                }
                // Frames before this tick (a camera added late) are skipped, not replayed.
                if t >= tick_start_ns {
                    out.push(at(t - tick_start_ns));
                }
                state.frames += 1;
            },
            CaptureSchedule::EveryMetres(d) => {
                let d = d as f64;
                if state.frames == 0 {
                    out.push(at(0));
                    state.frames = 1;
                    state.travelled = 0.0;
                }
                if let Some(seg) = segment {
                    let length = (seg.to - seg.from).as_dvec2().length();
                    if length > 0.0 && seg.drive_seconds > 0.0 {
                        let mut along = d - state.travelled;
                        while along <= length + 1e-12 {
                            let t = seg.turn_seconds
                                + seg.drive_seconds * min_jerk_inverse((along / length).min(1.0));
                            let ns = ((t * 1e9).round() as u64).min(tick_ns.saturating_sub(1));
                            out.push(at(ns));
                            state.frames += 1;
                            along += d;
                        }
                        state.travelled = length - (along - d);
                    }
                }
                return out;
            }
        }
        if !matches!(self, CaptureSchedule::FrameRate(_)) {
            state.frames += out.len() as u32;
        }
        out
    }
}

/// τ ∈ [0, 1] with s(τ) = `s` for the minimum-jerk profile (monotone, so bisection is exact
/// to the last bit of an f64 after 60 halvings).
pub fn min_jerk_inverse(s: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    if s <= 0.0 {
        return 0.0;
    }
    if s >= 1.0 {
        return 1.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if min_jerk(mid).0 < s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The planar pose (position, heading) of a camera's carrier at `offset_seconds` into the
/// tick, and the camera's pose from it: position in metres (z above the floor) and yaw,
/// radians counter-clockwise from +x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPlacement {
    /// Optical centre in the world frame, metres.
    pub position: glam::DVec3,
    /// Yaw of the optical axis from +x, counter-clockwise, radians.
    pub yaw: f64,
}

impl CameraPlacement {
    /// The camera at `mount` on a carrier at planar position `carrier` (metres) and heading
    /// `heading` (radians).
    pub fn from_carrier(carrier: glam::DVec2, heading: f64, mount: &MountPose) -> Self {
        let (s, c) = heading.sin_cos();
        let off = mount.offset.as_dvec3();
        Self {
            position: glam::DVec3::new(
                carrier.x + c * off.x - s * off.y,
                carrier.y + s * off.x + c * off.y,
                off.z,
            ),
            yaw: heading + mount.yaw as f64,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Scene-file form.
// ---------------------------------------------------------------------------------------

/// A camera as written in a scene's `cameras` list.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Name in outputs (default `cam<i>`).
    #[serde(default)]
    pub name: Option<String>,
    /// What carries it: `Agent(3)` or `Stand(x: 2.5, y: 1.5)`.
    pub mount: MountSpec,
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
#[derive(Clone, Debug, Deserialize)]
pub enum MountSpec {
    /// The agent with this index (scene order); the camera moves with it.
    Agent(u32),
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
}

/// The kind of camera.
#[derive(Clone, Debug, Deserialize)]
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
    /// A level pinhole camera.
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
    },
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
#[derive(Clone, Debug, Deserialize, Default)]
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
#[derive(Clone, Debug, Deserialize)]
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
#[derive(Clone, Copy, Debug, Deserialize)]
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
#[derive(Clone, Copy, Debug, Deserialize)]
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

/// Everything a camera entity starts with, resolved from a [`CameraSpec`].
#[derive(Clone, Debug)]
pub struct CameraSetup {
    /// Stable index.
    pub id: CameraId,
    /// Name.
    pub name: CameraName,
    /// The carrying agent's index, or `None` for a stand.
    pub agent: Option<u32>,
    /// The stand's pose (stands only).
    pub stand: Option<Pose>,
    /// Mount offset and yaw.
    pub mount: MountPose,
    /// 360° camera settings (exclusive with `perspective`).
    pub erp: Option<Camera360>,
    /// Pinhole settings.
    pub perspective: Option<PerspectiveCamera>,
    /// Schedule.
    pub schedule: CaptureSchedule,
    /// Operator body.
    pub operator: Option<CameraOperator>,
}

impl CameraSetup {
    /// Spawns the camera entity; `agent_entity` is the carrier (for mounted cameras).
    pub fn spawn(&self, world: &mut World, agent_entity: Option<Entity>) -> Entity {
        let mut e = world.spawn((
            self.id,
            self.name.clone(),
            self.mount,
            self.schedule,
            CaptureState::default(),
        ));
        if let Some(a) = agent_entity {
            e.insert(MountedOn(a));
        }
        if let Some(p) = self.stand {
            e.insert(p);
        }
        if let Some(c) = &self.erp {
            e.insert(c.clone());
        }
        if let Some(c) = self.perspective {
            e.insert(c);
        }
        if let Some(o) = self.operator {
            e.insert(o);
        }
        e.id()
    }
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
    /// Resolves and checks camera `i` of `scene` (with `agents` agents on `map`); errors point
    /// at the field, e.g. `cameras[1].mount`.
    pub fn resolve(
        &self,
        i: usize,
        scene: &Scene,
        agents: usize,
        map: &GridMap,
        world: &WorldConfig,
    ) -> Result<CameraSetup, SceneError> {
        let f = |name: &str| format!("cameras[{i}].{name}");
        let name = self.name.clone().unwrap_or_else(|| format!("cam{i}"));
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
        let (agent, stand) = match self.mount {
            MountSpec::Agent(a) => {
                if a as usize >= agents {
                    return Err(scene.error(
                        &f("mount"),
                        format!("agent {a} does not exist (the scene has {agents} agents)"),
                        format!("use Agent(0) … Agent({})", agents.saturating_sub(1)),
                    ));
                }
                (Some(a), None)
            }
            MountSpec::Stand { x, y, heading_deg } => {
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
                )
            }
        };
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
            } => {
                positive_size(scene, &f("kind"), *width, *height, 2, 16384)?;
                let fov_h = fov_ok(scene, &f("kind.fov_deg"), *fov_deg)?;
                (
                    None,
                    Some(PerspectiveCamera {
                        fov_h,
                        width: *width,
                        height: *height,
                    }),
                )
            }
        };
        let schedule = match self.every {
            ScheduleSpec::Ticks(k) if k >= 1 => CaptureSchedule::EveryTicks(k),
            ScheduleSpec::Metres(d) if d > 0.0 && d.is_finite() => {
                if agent.is_none() {
                    return Err(scene.error(
                        &f("every"),
                        "a camera on a stand never moves, so Metres(…) would capture once",
                        "use every: Ticks(1) or Hz(…) for a stand",
                    ));
                }
                CaptureSchedule::EveryMetres(d)
            }
            ScheduleSpec::Hz(hz) if hz > 0.0 && hz.is_finite() && hz <= 1e6 => {
                CaptureSchedule::FrameRate(hz)
            }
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
            agent,
            stand,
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
}

/// Resolves every camera of a scene, rejecting duplicate names.
pub fn resolve_cameras(
    scene: &Scene,
    agents: usize,
    map: &GridMap,
    world: &WorldConfig,
) -> Result<Vec<CameraSetup>, SceneError> {
    let mut out: Vec<CameraSetup> = Vec::new();
    for (i, spec) in scene.cameras.iter().enumerate() {
        let setup = spec.resolve(i, scene, agents, map, world)?;
        if let Some(j) = out.iter().position(|o| o.name == setup.name) {
            return Err(scene.error(
                &format!("cameras[{i}].name"),
                format!("cameras {j} and {i} are both named {:?}", setup.name.0),
                "give every camera its own name",
            ));
        }
        out.push(setup);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::resources::RobotModel;

    fn segment() -> MotionSegment {
        MotionSegment::plan(
            Pose {
                position: Vec2::ZERO,
                heading: 0.0,
            },
            Vec2::new(0.0, 1.0),
            RobotModel::DifferentialDrive,
            1.0,
            2.0,
        )
    }

    #[test]
    fn every_k_ticks_captures_at_tick_starts() {
        let s = CaptureSchedule::EveryTicks(3);
        let mut st = CaptureState::default();
        let mut times = Vec::new();
        for tick in 0..7u64 {
            for i in s.instants(&mut st, None, tick * 1_000, 1_000) {
                times.push(i.time_ns);
            }
        }
        assert_eq!(times, vec![0, 3_000, 6_000]);
        assert_eq!(st.frames, 3);
    }

    #[test]
    fn frame_rate_spreads_frames_across_ticks() {
        let s = CaptureSchedule::FrameRate(30.0);
        let mut st = CaptureState::default();
        let mut n = 0;
        for tick in 0..3u64 {
            let inst = s.instants(&mut st, None, tick * 1_000_000_000, 1_000_000_000);
            assert!(inst.iter().all(|i| i.offset_seconds < 1.0));
            n += inst.len();
        }
        assert_eq!(n, 90);
    }

    #[test]
    fn every_metres_lands_on_exact_path_positions() {
        let seg = segment();
        let s = CaptureSchedule::EveryMetres(0.3);
        let mut st = CaptureState::default();
        let inst = s.instants(&mut st, Some(&seg), 0, 5_000_000_000);
        // Start, then 0.3, 0.6, 0.9 m along the 1 m drive.
        assert_eq!(inst.len(), 4);
        for (k, i) in inst.iter().enumerate().skip(1) {
            let p = seg.sample(i.offset_seconds).position;
            assert!((p.y - 0.3f32 as f64 * k as f64).abs() < 1e-9, "{k}: {p}");
            assert!(i.offset_seconds > seg.turn_seconds);
        }
        assert!((st.travelled - (1.0 - 3.0 * 0.3f32 as f64)).abs() < 1e-9);
        // The next tick continues the count: 0.2 m into the next metre.
        let next = MotionSegment::plan(
            seg.end_pose(),
            Vec2::new(0.0, 2.0),
            RobotModel::DifferentialDrive,
            1.0,
            2.0,
        );
        let inst = s.instants(&mut st, Some(&next), 5_000_000_000, 5_000_000_000);
        let p = next.sample(inst[0].offset_seconds).position;
        assert!((p.y - 4.0 * 0.3f32 as f64).abs() < 1e-9, "{p}");
    }

    #[test]
    fn min_jerk_inverse_inverts() {
        for k in 0..=20 {
            let tau = k as f64 / 20.0;
            let s = min_jerk(tau).0;
            assert!((min_jerk_inverse(s) - tau).abs() < 1e-9);
        }
    }

    #[test]
    fn camera_sits_at_its_mount_offset() {
        let m = MountPose {
            offset: glam::Vec3::new(0.2, 0.1, 1.0),
            yaw: std::f32::consts::FRAC_PI_2,
        };
        let p = CameraPlacement::from_carrier(
            glam::DVec2::new(1.0, 2.0),
            std::f64::consts::FRAC_PI_2,
            &m,
        );
        assert!((p.position - glam::DVec3::new(0.9, 2.2, 1.0)).length() < 1e-6);
        assert!((p.yaw - std::f64::consts::PI).abs() < 1e-6);
    }
}
