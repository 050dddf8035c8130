//! Ground-truth IMU kinematics along the robot's planar trajectory: angular velocity,
//! specific force (a − g, with the lever-arm terms α × r + ω × (ω × r) of an off-centre
//! mount) and the Earth field, all rotated into the IMU frame.

use glam::{DVec2, DVec3};
use panofleet_engine::components::MountPose;
use panofleet_engine::imu::{Imu, SensorKind};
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

/// What one sensor of a perfect IMU reads (the matching field of [`imu_kinematics`]),
/// computed with a single sine and cosine: angular velocity (rad/s), specific force (m/s²)
/// or magnetic field (µT) in the IMU frame. `mount_yaw_sin_cos` is the sine and cosine of
/// the mount's yaw.
#[inline]
pub fn sensor_reading(
    kind: SensorKind,
    m: &MotionSample,
    mount: &MountPose,
    mount_yaw_sin_cos: (f64, f64),
    imu: &Imu,
) -> DVec3 {
    let (sy, cy) = mount_yaw_sin_cos;
    // Body frame → IMU frame: a rotation by −mount yaw about z.
    let to_imu = |v: DVec3| DVec3::new(cy * v.x + sy * v.y, -sy * v.x + cy * v.y, v.z);
    match kind {
        SensorKind::Gyroscope => DVec3::new(0.0, 0.0, m.yaw_rate),
        SensorKind::Accelerometer => {
            let (s, c) = m.heading.sin_cos();
            let a = m.acceleration;
            // The centre's acceleration in the body frame, plus the lever-arm terms
            // α × r + ω × (ω × r) of the mount offset r (body frame), plus gravity.
            let r = mount.offset.as_dvec3();
            let (w, alpha) = (m.yaw_rate, m.yaw_acceleration);
            let body = DVec3::new(
                c * a.x + s * a.y - alpha * r.y - w * w * r.x,
                -s * a.x + c * a.y + alpha * r.x - w * w * r.y,
                imu.gravity,
            );
            to_imu(body)
        }
        SensorKind::Magnetometer => {
            let (s, c) = m.heading.sin_cos();
            let f = imu.magnetic_field;
            to_imu(DVec3::new(c * f[0] + s * f[1], -s * f[0] + c * f[1], f[2]))
        }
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
    fn single_sensor_readings_equal_the_full_kinematics() {
        let imu = Imu::ideal();
        let mount = MountPose {
            offset: Vec3::new(0.3, -0.2, 0.7),
            yaw: 0.8,
        };
        let m = MotionSample {
            position: glam::DVec2::new(1.0, 2.0),
            heading: -2.1,
            velocity: glam::DVec2::new(0.4, -0.3),
            acceleration: glam::DVec2::new(1.5, 0.7),
            yaw_rate: 1.3,
            yaw_acceleration: -2.2,
        };
        let k = imu_kinematics(&m, &mount, &imu);
        let sc = (mount.yaw as f64).sin_cos();
        let read = |kind| sensor_reading(kind, &m, &mount, sc, &imu);
        assert!((read(SensorKind::Gyroscope) - k.angular_velocity).length() < 1e-12);
        assert!((read(SensorKind::Accelerometer) - k.specific_force).length() < 1e-9);
        assert!((read(SensorKind::Magnetometer) - k.magnetic_field).length() < 1e-9);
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
