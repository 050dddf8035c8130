//! Continuous motion between cell centres within one tick: minimum-jerk profiles
//! s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (Flash & Hogan 1985), so that position, velocity and
//! acceleration are continuous and zero-velocity, zero-acceleration at cell centres.
//!
//! A holonomic robot translates from the tick's start (duration 1.875·d / v_max, which makes
//! the peak speed v_max) and keeps its heading. A differential-drive robot first turns in
//! place towards the next cell (duration 1.875·|Δθ| / ω_max), then drives. The robot then
//! waits at the cell centre until the tick ends. Cameras, IMUs and the physics check all
//! sample this one trajectory.

use glam::Vec2;

use crate::components::Pose;
use crate::resources::RobotModel;

/// Peak of ds/dτ for the minimum-jerk profile.
pub const MIN_JERK_PEAK_RATE: f64 = 1.875;

/// The shortest tick (seconds) in which the robot can make any single-cell move.
pub fn tick_seconds_needed(
    model: RobotModel,
    cell_size: f32,
    max_speed: f32,
    max_yaw_rate: f32,
) -> f64 {
    let drive = MIN_JERK_PEAK_RATE * cell_size as f64 / max_speed as f64;
    match model {
        RobotModel::Holonomic => drive,
        RobotModel::DifferentialDrive => {
            drive + MIN_JERK_PEAK_RATE * std::f64::consts::PI / max_yaw_rate as f64
        }
    }
}

/// Minimum-jerk profile: (s, ds/dτ, d²s/dτ²) at τ ∈ [0, 1] (clamped).
pub fn min_jerk(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let t3 = t2 * t;
    (
        10.0 * t3 - 15.0 * t3 * t + 6.0 * t3 * t2,
        30.0 * t2 - 60.0 * t3 + 30.0 * t3 * t,
        60.0 * t - 180.0 * t2 + 120.0 * t3,
    )
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    if a > -std::f64::consts::PI && a <= std::f64::consts::PI {
        return a;
    }
    let tau = std::f64::consts::TAU;
    let mut x = a % tau;
    if x <= -std::f64::consts::PI {
        x += tau;
    } else if x > std::f64::consts::PI {
        x -= tau;
    }
    x
}

/// The motion of one robot during the current tick (a component on each agent, written in
/// `Move`, sampled by sensors in `Sense360`).
#[derive(bevy_ecs::prelude::Component, Clone, Copy, Debug, PartialEq)]
pub struct MotionSegment {
    /// Position at the tick's start, metres.
    pub from: Vec2,
    /// Position at the tick's end, metres.
    pub to: Vec2,
    /// Heading at the start, radians.
    pub heading_from: f32,
    /// Signed heading change of the turn phase, radians.
    pub turn: f32,
    /// Turn phase duration, seconds (0 for none).
    pub turn_seconds: f64,
    /// Drive phase duration, seconds (0 for none); the drive starts when the turn ends.
    pub drive_seconds: f64,
}

/// Pose and its derivatives at one instant of a segment (world frame).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MotionSample {
    /// Position, metres.
    pub position: glam::DVec2,
    /// Heading, radians.
    pub heading: f64,
    /// Linear velocity, metres per second.
    pub velocity: glam::DVec2,
    /// Linear acceleration, metres per second squared.
    pub acceleration: glam::DVec2,
    /// Yaw rate, radians per second.
    pub yaw_rate: f64,
    /// Yaw acceleration, radians per second squared.
    pub yaw_acceleration: f64,
}

impl MotionSegment {
    /// A robot standing still at `pose`.
    pub fn rest(pose: Pose) -> Self {
        Self {
            from: pose.position,
            to: pose.position,
            heading_from: pose.heading,
            turn: 0.0,
            turn_seconds: 0.0,
            drive_seconds: 0.0,
        }
    }

    /// The segment from `pose` to the centre `to` for the given robot model and speeds.
    pub fn plan(
        pose: Pose,
        to: Vec2,
        model: RobotModel,
        max_speed: f32,
        max_yaw_rate: f32,
    ) -> Self {
        let delta = to - pose.position;
        let d = delta.length() as f64;
        if d < 1e-9 {
            return Self::rest(pose);
        }
        let drive_seconds = MIN_JERK_PEAK_RATE * d / max_speed as f64;
        let (turn, turn_seconds) = match model {
            RobotModel::Holonomic => (0.0, 0.0),
            RobotModel::DifferentialDrive => {
                let target = (delta.y as f64).atan2(delta.x as f64);
                let t = wrap_angle(target - pose.heading as f64);
                if t.abs() < 1e-9 {
                    (0.0, 0.0)
                } else {
                    (t as f32, MIN_JERK_PEAK_RATE * t.abs() / max_yaw_rate as f64)
                }
            }
        };
        Self {
            from: pose.position,
            to,
            heading_from: pose.heading,
            turn,
            turn_seconds,
            drive_seconds,
        }
    }

    /// Seconds after the tick's start at which the robot comes to rest.
    pub fn duration(&self) -> f64 {
        self.turn_seconds + self.drive_seconds
    }

    /// Heading at the end of the segment, radians, wrapped to (−π, π].
    pub fn heading_to(&self) -> f32 {
        wrap_angle(self.heading_from as f64 + self.turn as f64) as f32
    }

    /// The pose at the end of the segment.
    pub fn end_pose(&self) -> Pose {
        Pose {
            position: self.to,
            heading: self.heading_to(),
        }
    }

    /// Pose and derivatives `t` seconds after the tick's start (clamped to the segment).
    pub fn sample(&self, t: f64) -> MotionSample {
        let from = self.from.as_dvec2();
        let delta = (self.to - self.from).as_dvec2();
        let mut out = MotionSample {
            position: from,
            heading: self.heading_from as f64,
            ..Default::default()
        };
        if self.turn_seconds > 0.0 {
            let tau = t / self.turn_seconds;
            let (s, ds, dds) = min_jerk(tau);
            out.heading = self.heading_from as f64 + self.turn as f64 * s;
            if (0.0..=1.0).contains(&tau) {
                out.yaw_rate = self.turn as f64 * ds / self.turn_seconds;
                out.yaw_acceleration =
                    self.turn as f64 * dds / (self.turn_seconds * self.turn_seconds);
            }
        }
        if self.drive_seconds > 0.0 {
            let tau = (t - self.turn_seconds) / self.drive_seconds;
            let (s, ds, dds) = min_jerk(tau);
            out.position = from + delta * s;
            if (0.0..=1.0).contains(&tau) {
                out.velocity = delta * (ds / self.drive_seconds);
                out.acceleration = delta * (dds / (self.drive_seconds * self.drive_seconds));
            }
        }
        out.heading = wrap_angle(out.heading);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_is_smooth_and_peaks_at_1_875() {
        assert_eq!(min_jerk(0.0), (0.0, 0.0, 0.0));
        let (s, ds, dds) = min_jerk(1.0);
        assert!((s - 1.0).abs() < 1e-12 && ds.abs() < 1e-12 && dds.abs() < 1e-12);
        assert!((min_jerk(0.5).1 - MIN_JERK_PEAK_RATE).abs() < 1e-12);
    }

    #[test]
    fn velocity_is_the_derivative_of_position() {
        let seg = MotionSegment::plan(
            Pose {
                position: Vec2::ZERO,
                heading: 0.0,
            },
            Vec2::new(0.0, 1.0),
            RobotModel::DifferentialDrive,
            1.0,
            2.0,
        );
        assert!((seg.turn - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        let h = 1e-5;
        for k in 1..40 {
            let t = seg.duration() * k as f64 / 40.0;
            let a = seg.sample(t - h);
            let b = seg.sample(t + h);
            let m = seg.sample(t);
            let v = (b.position - a.position) / (2.0 * h);
            assert!((v - m.velocity).length() < 1e-4, "t={t}");
            assert!(((b.heading - a.heading) / (2.0 * h) - m.yaw_rate).abs() < 1e-4);
            let acc = (b.velocity - a.velocity) / (2.0 * h);
            assert!((acc - m.acceleration).length() < 1e-3);
        }
        let end = seg.sample(seg.duration() + 0.5);
        assert!((end.position - glam::DVec2::new(0.0, 1.0)).length() < 1e-12);
        assert_eq!(end.velocity, glam::DVec2::ZERO);
    }

    #[test]
    fn holonomic_peak_speed_is_max_speed() {
        let seg = MotionSegment::plan(
            Pose::default(),
            Vec2::new(1.0, 0.0),
            RobotModel::Holonomic,
            2.0,
            1.0,
        );
        let v = seg.sample(seg.drive_seconds / 2.0).velocity.length();
        assert!((v - 2.0).abs() < 1e-9);
        assert_eq!(seg.turn_seconds, 0.0);
    }
}
