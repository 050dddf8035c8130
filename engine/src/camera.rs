//! Cameras: the `Camera360` (equirectangular, thesis §3.3.1) and `PerspectiveCamera`
//! components, their perspective views, the resolved setup a camera entity is spawned from,
//! and the capture schedule (every k ticks, every d metres travelled, or at a frame rate)
//! solved exactly on the continuous minimum-jerk trajectory. The scene-file form of a camera
//! is the capture plugin's section (panofleet-capture, `spec`).
//!
//! Angles inside the engine are radians. Scene files write degrees (`*_deg`). A camera's
//! mount yaw follows the engine's headings (counter-clockwise, +90° faces the carrier's
//! left); a perspective view's yaw follows the thesis and py360convert (clockwise, +90° is
//! the view named `right`).

use bevy_ecs::prelude::*;
use glam::Vec2;

use crate::components::{MountPose, MountedOn, Pose};
use crate::motion::{MotionSegment, min_jerk};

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

/// A pinhole camera with square pixels and the principal point at the image centre: level,
/// or sweeping its heading and pitch as a person scans a room with a phone.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct PerspectiveCamera {
    /// Horizontal field of view, radians (72° like the thesis's phone camera by default).
    pub fov_h: f32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The heading and pitch sweep, if the camera scans (else it stays level).
    pub scan: Option<CameraScan>,
}

impl Default for PerspectiveCamera {
    fn default() -> Self {
        Self {
            fov_h: 72f32.to_radians(),
            width: 640,
            height: 480,
            scan: None,
        }
    }
}

/// How a hand-held camera sweeps while its carrier moves: the heading swings
/// `yaw_amplitude` either way of the carrier's facing, and the pitch between `pitch_min` and
/// `pitch_max`, each as a sine of its own period (the two periods differ, so the sweep
/// covers the whole band over a walk).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraScan {
    /// Largest heading offset either way, radians.
    pub yaw_amplitude: f32,
    /// Lowest pitch, radians (negative looks down).
    pub pitch_min: f32,
    /// Highest pitch, radians.
    pub pitch_max: f32,
    /// Period of the heading swing, seconds.
    pub yaw_period_s: f64,
    /// Period of the pitch swing, seconds.
    pub pitch_period_s: f64,
}

impl CameraScan {
    /// The (yaw, pitch) offsets at simulated time `seconds`, radians; the yaw in the views'
    /// convention (clockwise, +π/2 looks right), the pitch positive up.
    pub fn at(&self, seconds: f64) -> (f32, f32) {
        let tau = std::f64::consts::TAU;
        let yaw = self.yaw_amplitude as f64 * (tau * seconds / self.yaw_period_s).sin();
        let mid = 0.5 * (self.pitch_min + self.pitch_max) as f64;
        let half = 0.5 * (self.pitch_max - self.pitch_min) as f64;
        let pitch = mid + half * (tau * seconds / self.pitch_period_s).sin();
        (yaw as f32, pitch as f32)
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

/// Which way a camera carried round an [`OrbitPath`] looks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
pub enum OrbitFacing {
    /// Along the direction of travel (a person walking with the camera held in front).
    #[default]
    Forward,
    /// Away from the circle's centre.
    Outward,
    /// Towards the circle's centre.
    Inward,
}

/// A camera carried counter-clockwise round a circle at constant speed, one loop per
/// `period_seconds` of simulated time (a camera operator walking a loop, thesis §3.4).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct OrbitPath {
    /// Centre of the circle (x, y), metres.
    pub center: glam::DVec2,
    /// Radius, metres.
    pub radius: f64,
    /// Time of one loop, seconds.
    pub period_seconds: f64,
    /// Angle of the start position from +x, counter-clockwise, radians.
    pub start: f64,
    /// Which way it looks.
    pub facing: OrbitFacing,
}

impl OrbitPath {
    /// The carrier's planar position (metres) and heading (radians) at simulated time
    /// `seconds`.
    pub fn carrier_at(&self, seconds: f64) -> (glam::DVec2, f64) {
        let a = self.start + std::f64::consts::TAU * seconds / self.period_seconds;
        let (s, c) = a.sin_cos();
        let position = self.center + glam::DVec2::new(c, s) * self.radius;
        let heading = match self.facing {
            OrbitFacing::Forward => a + std::f64::consts::FRAC_PI_2,
            OrbitFacing::Outward => a,
            OrbitFacing::Inward => a + std::f64::consts::PI,
        };
        (position, heading)
    }
}

/// Everything a camera entity starts with, resolved from a scene's
/// [`CameraSpec`](crate::scene::CameraSpec).
#[derive(Clone, Debug)]
pub struct CameraSetup {
    /// Index in the scene's `cameras` list.
    pub id: CameraId,
    /// Folder name in outputs.
    pub name: CameraName,
    /// The carrying agent's index, or `None` for a stand.
    pub agent: Option<u32>,
    /// The stand's pose (stands only).
    pub stand: Option<Pose>,
    /// The circle it is carried round (orbits only).
    pub orbit: Option<OrbitPath>,
    /// Mount offset and yaw.
    pub mount: MountPose,
    /// 360° camera settings (exclusive with `perspective`).
    pub erp: Option<Camera360>,
    /// Pinhole settings.
    pub perspective: Option<PerspectiveCamera>,
    /// When it captures.
    pub schedule: CaptureSchedule,
    /// The person standing beside it, if any.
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
        if let Some(o) = self.orbit {
            e.insert(o);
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
