//! Exports for the tools users already run: a EuRoC-style folder (`mav0/imu0/data.csv`,
//! `mav0/cam0/data.csv` + images, `sensor.yaml` files, the ground-truth state) as Kalibr,
//! OpenVINS, VINS-Mono and ORB-SLAM3 read it, and the IMU noise parameters as a Kalibr
//! `imu.yaml`. Every file is written atomically.

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

use glam::{DMat3, DQuat, DVec3};
use panofleet_engine::imu::Imu;
use panofleet_engine::io::write_atomic;
use panofleet_systems::sensors::{ImuTruth, SyncedSample};

/// A failure while exporting.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A file could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

fn write_file(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), ExportError> {
    write_atomic(path, fill).map_err(|source| ExportError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// The Kalibr `imu.yaml` for an IMU model at `update_rate` Hz (the rate the samples are
/// delivered at, for Kalibr's discretisation).
pub fn kalibr_imu_yaml(imu: &Imu, update_rate: f64) -> String {
    format!(
        "# IMU noise model (Kalibr / OpenVINS), continuous time, of the simulated {name}.\n\
         #Accelerometers\n\
         accelerometer_noise_density: {an:e}   #Noise density (continuous-time) [m/s^2/sqrt(Hz)]\n\
         accelerometer_random_walk:   {ar:e}   #Bias random walk [m/s^3/sqrt(Hz)]\n\
         \n\
         #Gyroscopes\n\
         gyroscope_noise_density:     {gn:e}   #Noise density (continuous-time) [rad/s/sqrt(Hz)]\n\
         gyroscope_random_walk:       {gr:e}   #Bias random walk [rad/s^2/sqrt(Hz)]\n\
         \n\
         rostopic:                    /imu0      #the IMU ROS topic\n\
         update_rate:                 {update_rate:.3}      #Hz (for discretization of the values above)\n",
        name = imu.model_name,
        an = imu.accel.noise_density,
        ar = imu.accel.random_walk,
        gn = imu.gyro.noise_density,
        gr = imu.gyro.random_walk,
    )
}

/// A camera of the EuRoC export.
#[derive(Clone, Debug, PartialEq)]
pub struct EurocCamera {
    /// ERP width, pixels.
    pub width: u32,
    /// ERP height, pixels.
    pub height: u32,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Rotation of the camera axes (OpenCV: x right, y down, z forward) into the IMU (body)
    /// frame: x_imu = R·x_cam.
    pub rotation_imu_cam: DMat3,
    /// Camera centre in the IMU frame, metres.
    pub translation_imu_cam: DVec3,
}

/// One image of the EuRoC export.
#[derive(Clone, Debug, PartialEq)]
pub struct EurocImage {
    /// Timestamp on the IMU clock, nanoseconds (video time + t_s).
    pub time_ns: i64,
    /// The image file to link or copy into `cam0/data/<time_ns>.png`.
    pub source: PathBuf,
}

fn yaml_matrix(rows: &[[f64; 4]; 4]) -> String {
    let mut s = String::from("  cols: 4\n  rows: 4\n  data: [");
    for (i, r) in rows.iter().enumerate() {
        for (j, v) in r.iter().enumerate() {
            if i + j > 0 {
                s.push_str(", ");
            }
            if j == 0 && i > 0 {
                s.push_str("\n         ");
            }
            let _ = write!(s, "{v:.9}");
        }
    }
    s.push_str("]\n");
    s
}

fn transform_rows(r: DMat3, t: DVec3) -> [[f64; 4]; 4] {
    let c = r.to_cols_array_2d();
    [
        [c[0][0], c[1][0], c[2][0], t.x],
        [c[0][1], c[1][1], c[2][1], t.y],
        [c[0][2], c[1][2], c[2][2], t.z],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// Writes the EuRoC-style folder `dir/mav0/…` and `dir/imu.yaml`.
///
/// - `imu0/data.csv`: timestamp [ns], w_x, w_y, w_z [rad/s], a_x, a_y, a_z [m/s²] at the gyro
///   timestamps (the synchronised stream);
/// - `cam0/data.csv` + `cam0/data/<timestamp>.png` (hard links to the recording's frames
///   where the file system allows, copies otherwise);
/// - `state_groundtruth_estimate0/data.csv`: the IMU's true pose, velocity and biases;
/// - `sensor.yaml` files with the extrinsics `T_BS` (body = IMU frame), rates, noise and
///   the equirectangular camera model.
pub fn write_euroc(
    dir: &Path,
    imu: &Imu,
    synced: &[SyncedSample],
    truth: &[ImuTruth],
    camera: Option<(&EurocCamera, &[EurocImage])>,
) -> Result<(), ExportError> {
    let mav = dir.join("mav0");
    let rate = measured_rate(synced.iter().map(|s| s.time_ns)).unwrap_or(imu.gyro.rate_hz);
    write_file(&mav.join("imu0/data.csv"), |w| {
        writeln!(
            w,
            "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
        )?;
        for s in synced {
            let (g, a) = (s.gyro, s.accel);
            writeln!(
                w,
                "{},{},{},{},{},{},{}",
                s.time_ns, g[0], g[1], g[2], a[0], a[1], a[2]
            )?;
        }
        Ok(())
    })?;
    let identity = transform_rows(DMat3::IDENTITY, DVec3::ZERO);
    let imu_yaml = format!(
        "# General sensor definitions.\nsensor_type: imu\ncomment: panofleet simulated {name}\n\n\
         # Sensor extrinsics wrt. the body-frame (the body frame is the IMU frame).\nT_BS:\n{tbs}\n\
         rate_hz: {rate:.3}\n\n\
         # inertial sensor noise model parameters (static)\n\
         gyroscope_noise_density: {gn:e}     # [ rad / s / sqrt(Hz) ]   ( gyro \"white noise\" )\n\
         gyroscope_random_walk: {gr:e}       # [ rad / s^2 / sqrt(Hz) ] ( gyro bias diffusion )\n\
         accelerometer_noise_density: {an:e} # [ m / s^2 / sqrt(Hz) ]   ( accel \"white noise\" )\n\
         accelerometer_random_walk: {ar:e}   # [ m / s^3 / sqrt(Hz) ].  ( accel bias diffusion )\n",
        name = imu.model_name,
        tbs = yaml_matrix(&identity),
        gn = imu.gyro.noise_density,
        gr = imu.gyro.random_walk,
        an = imu.accel.noise_density,
        ar = imu.accel.random_walk,
    );
    write_file(&mav.join("imu0/sensor.yaml"), |w| {
        w.write_all(imu_yaml.as_bytes())
    })?;
    write_file(&dir.join("imu.yaml"), |w| {
        w.write_all(kalibr_imu_yaml(imu, rate).as_bytes())
    })?;
    // Ground truth: pose of the IMU frame in the world, velocity, and the true biases at
    // the same gyro timestamps (biases from the synchronised stream).
    let bias: std::collections::HashMap<i64, &SyncedSample> =
        synced.iter().map(|s| (s.time_ns, s)).collect();
    write_file(&mav.join("state_groundtruth_estimate0/data.csv"), |w| {
        writeln!(
            w,
            "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
        )?;
        for t in truth {
            let Some(s) = bias.get(&t.time_ns) else {
                continue;
            };
            let k = &t.kinematics;
            let q = DQuat::from_rotation_z(k.yaw);
            let (p, v, bg, ba) = (k.position, k.velocity, s.gyro_bias, s.accel_bias);
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                t.time_ns,
                p.x,
                p.y,
                p.z,
                q.w,
                q.x,
                q.y,
                q.z,
                v.x,
                v.y,
                v.z,
                bg[0],
                bg[1],
                bg[2],
                ba[0],
                ba[1],
                ba[2]
            )?;
        }
        Ok(())
    })?;
    if let Some((cam, images)) = camera {
        let data = mav.join("cam0/data");
        std::fs::create_dir_all(&data).map_err(|source| ExportError::Write {
            path: data.clone(),
            source,
        })?;
        for img in images {
            let target = data.join(format!("{}.png", img.time_ns));
            let _ = std::fs::remove_file(&target);
            if std::fs::hard_link(&img.source, &target).is_err() {
                let bytes = std::fs::read(&img.source).map_err(|source| ExportError::Write {
                    path: img.source.clone(),
                    source,
                })?;
                write_file(&target, |w| w.write_all(&bytes))?;
            }
        }
        write_file(&mav.join("cam0/data.csv"), |w| {
            writeln!(w, "#timestamp [ns],filename")?;
            for img in images {
                writeln!(w, "{},{}.png", img.time_ns, img.time_ns)?;
            }
            Ok(())
        })?;
        let f = cam.width as f64 / std::f64::consts::TAU;
        let cam_yaml = format!(
            "# General sensor definitions.\nsensor_type: camera\ncomment: panofleet simulated 360° camera (equirectangular frames)\n\n\
             # Sensor extrinsics wrt. the body-frame (the IMU frame); camera axes x right, y down, z forward.\nT_BS:\n{tbs}\n\
             # Camera specific definitions.\nrate_hz: {rate:.3}\nresolution: [{w}, {h}]\n\
             camera_model: equirectangular\n\
             intrinsics: [{f:.6}, {f:.6}, {cx:.6}, {cy:.6}] #fu, fv, cu, cv: col = cu + fu*longitude, row = cv - fv*latitude\n\
             distortion_model: none\ndistortion_coefficients: []\n",
            tbs = yaml_matrix(&transform_rows(
                cam.rotation_imu_cam,
                cam.translation_imu_cam
            )),
            rate = cam.rate_hz,
            w = cam.width,
            h = cam.height,
            cx = (cam.width as f64 - 1.0) / 2.0,
            cy = (cam.height as f64 - 1.0) / 2.0,
        );
        write_file(&mav.join("cam0/sensor.yaml"), |w| {
            w.write_all(cam_yaml.as_bytes())
        })?;
    }
    Ok(())
}

/// Mean rate of increasing timestamps (ns), Hz.
pub fn measured_rate(times: impl Iterator<Item = i64>) -> Option<f64> {
    let (mut first, mut last, mut n) = (None, 0i64, 0u64);
    for t in times {
        first.get_or_insert(t);
        last = t;
        n += 1;
    }
    let first = first?;
    (n >= 2 && last > first).then(|| (n - 1) as f64 * 1e9 / (last - first) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use panofleet_engine::imu::ImuPreset;

    #[test]
    fn kalibr_yaml_carries_the_preset_noise() {
        let y = kalibr_imu_yaml(&ImuPreset::Adis16448.model(), 200.0);
        assert!(y.contains("gyroscope_noise_density:     1.7e-4"), "{y}");
        assert!(y.contains("gyroscope_random_walk:       1.94e-5"), "{y}");
        assert!(y.contains("accelerometer_noise_density: 2e-3"), "{y}");
        assert!(y.contains("accelerometer_random_walk:   3e-3"), "{y}");
        assert!(y.contains("update_rate:                 200.000"), "{y}");
    }

    #[test]
    fn transforms_are_written_row_major() {
        let r = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let rows = transform_rows(r, DVec3::new(1.0, 2.0, 3.0));
        assert!((rows[0][1] + 1.0).abs() < 1e-12 && (rows[1][0] - 1.0).abs() < 1e-12);
        assert_eq!([rows[0][3], rows[1][3], rows[2][3]], [1.0, 2.0, 3.0]);
    }
}
