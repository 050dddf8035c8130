//! Ground-truth IMU kinematics along the robot's planar trajectory: angular velocity,
//! specific force (a − g, with the lever-arm terms α × r + ω × (ω × r) of an off-centre
//! mount) and the Earth field, all rotated into the IMU frame.

use glam::{DVec2, DVec3};
use panofleet_engine::components::MountPose;
use panofleet_engine::imu::Imu;
use panofleet_engine::motion::MotionSample;

/// What a perfect IMU would measure at one instant, and where it is.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ImuKinematics {
    /// IMU position in the world frame (x east, y north, z up), metres.
    pub position: DVec3,
    /// Yaw of the IMU axes in the world (body heading + mount yaw), radians.
    pub yaw: f64,
    /// IMU velocity in the world frame, m/s.
    pub velocity: DVec3,
    /// IMU acceleration in the world frame (gravity not included), m/s².
    pub acceleration: DVec3,
    /// Angular velocity in the IMU frame, rad/s.
    pub angular_velocity: DVec3,
    /// Specific force (acceleration − gravity) in the IMU frame, m/s².
    pub specific_force: DVec3,
    /// Magnetic field in the IMU frame, µT.
    pub magnetic_field: DVec3,
}

/// Rotates `v` about z by `angle` radians.
pub fn rotate_z(v: DVec3, angle: f64) -> DVec3 {
    let (s, c) = angle.sin_cos();
    DVec3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// The ground truth of an IMU with `mount` on a body moving as `m` (world frame).
pub fn imu_kinematics(m: &MotionSample, mount: &MountPose, imu: &Imu) -> ImuKinematics {
    let heading = m.heading;
    let r = rotate_z(mount.offset.as_dvec3(), heading);
    let w = m.yaw_rate;
    let alpha = m.yaw_acceleration;
    let perp = DVec3::new(-r.y, r.x, 0.0);
    let lift = |v: DVec2| DVec3::new(v.x, v.y, 0.0);
    let velocity = lift(m.velocity) + w * perp;
    let acceleration = lift(m.acceleration) + alpha * perp - w * w * DVec3::new(r.x, r.y, 0.0);
    let yaw = heading + mount.yaw as f64;
    let specific_force_world = acceleration + DVec3::new(0.0, 0.0, imu.gravity);
    let field = DVec3::from_array(imu.magnetic_field);
    ImuKinematics {
        position: lift(m.position) + r,
        yaw,
        velocity,
        acceleration,
        angular_velocity: DVec3::new(0.0, 0.0, w),
        specific_force: rotate_z(specific_force_world, -yaw),
        magnetic_field: rotate_z(field, -yaw),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn a_resting_imu_feels_gravity_up_and_the_field_in_its_frame() {
        let imu = Imu::ideal();
        let m = MotionSample {
            heading: std::f64::consts::FRAC_PI_2,
            ..Default::default()
        };
        let k = imu_kinematics(&m, &MountPose::default(), &imu);
        assert!((k.specific_force - DVec3::new(0.0, 0.0, imu.gravity)).length() < 1e-12);
        // Facing north: the north component of the field lies along the IMU's +x.
        assert!((k.magnetic_field.x - imu.magnetic_field[1]).abs() < 1e-9);
        assert!(k.magnetic_field.y.abs() < 1e-9);
    }

    #[test]
    fn spinning_in_place_gives_centripetal_force_towards_the_centre() {
        let imu = Imu::ideal();
        let m = MotionSample {
            yaw_rate: 2.0,
            ..Default::default()
        };
        let mount = MountPose {
            offset: Vec3::new(0.5, 0.0, 0.0),
            yaw: 0.0,
        };
        let k = imu_kinematics(&m, &mount, &imu);
        // a = −ω² r along x (towards the centre), tangential velocity ω r along y.
        assert!((k.specific_force.x + 4.0 * 0.5).abs() < 1e-12);
        assert!((k.velocity.y - 1.0).abs() < 1e-12);
        assert_eq!(k.angular_velocity, DVec3::new(0.0, 0.0, 2.0));
    }
}
