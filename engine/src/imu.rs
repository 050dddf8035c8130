//! IMUs: the `Imu` component (gyroscope, accelerometer, magnetometer, each with its rate,
//! timestamp jitter, quantisation and the Kalibr/OpenVINS noise model: white noise of a
//! continuous-time density, bias random walk, turn-on bias), its presets and the scene's
//! `imus` entries.
//!
//! Units: gyroscope rad/s, accelerometer m/s² (specific force, gravity included),
//! magnetometer µT. Noise densities are continuous-time: rad/s/√Hz, m/s²/√Hz, µT/√Hz; bias
//! random walks rad/s²/√Hz, m/s³/√Hz, µT/s/√Hz (Kalibr's `*_noise_density` and
//! `*_random_walk`). Times are nanoseconds.

use bevy_ecs::prelude::*;
use serde::Deserialize;

use crate::components::MountPose;
use crate::scene::{Scene, SceneError};

/// The IMU's stable index: 0..n in the order the scene's `imus` entries expand (entry by
/// entry, agents in id order). Noise and jitter streams are seeded by it.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ImuId(pub u32);

/// One of the three sensors of an IMU.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SensorKind {
    /// Angular velocity, rad/s, body frame.
    Gyroscope,
    /// Specific force (acceleration minus gravity), m/s², body frame.
    Accelerometer,
    /// Magnetic flux density, µT, body frame.
    Magnetometer,
}

impl SensorKind {
    /// The three sensors in their usual order.
    pub const ALL: [SensorKind; 3] = [
        SensorKind::Gyroscope,
        SensorKind::Accelerometer,
        SensorKind::Magnetometer,
    ];

    /// The unit of a reading.
    pub fn unit(self) -> &'static str {
        match self {
            SensorKind::Gyroscope => "rad/s",
            SensorKind::Accelerometer => "m/s²",
            SensorKind::Magnetometer => "µT",
        }
    }

    /// The lower-case name used in scene fields (`gyro`, `accel`, `mag`).
    pub fn field(self) -> &'static str {
        match self {
            SensorKind::Gyroscope => "gyro",
            SensorKind::Accelerometer => "accel",
            SensorKind::Magnetometer => "mag",
        }
    }
}

/// Model of one sensor of an IMU: sampling, timestamps and noise. All noise terms are per
/// axis and independent between axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// Nominal sample rate, Hz.
    pub rate_hz: f64,
    /// Time of the first sample after the simulation starts, nanoseconds (sensors start at
    /// different times, as on a phone; the two-stage interpolation discards what comes
    /// before all three run).
    pub start_ns: u64,
    /// Standard deviation of the timestamp jitter around the nominal sample time,
    /// nanoseconds (0 = a perfectly regular clock). Timestamps stay strictly increasing.
    pub jitter_ns: f64,
    /// Continuous-time white-noise density σ (unit/√Hz); a sample at interval Δt gets
    /// white noise of σ/√Δt.
    pub noise_density: f64,
    /// Continuous-time bias random walk σ_b (unit/s/√Hz); the bias moves by σ_b·√Δt·N(0,1)
    /// per sample.
    pub random_walk: f64,
    /// Standard deviation of the constant bias drawn when the sensor turns on (unit).
    pub turn_on_bias: f64,
    /// Quantisation step of a reading (unit); 0 = no quantisation.
    pub resolution: f64,
    /// Full-scale range (unit): readings saturate at ±range; 0 = unlimited.
    pub range: f64,
}

impl SensorModel {
    /// A perfect sensor at `rate_hz`: no noise, no bias, no jitter, no quantisation.
    pub fn ideal(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            start_ns: 0,
            jitter_ns: 0.0,
            noise_density: 0.0,
            random_walk: 0.0,
            turn_on_bias: 0.0,
            resolution: 0.0,
            range: 0.0,
        }
    }

    /// Nominal sample period, nanoseconds.
    pub fn period_ns(&self) -> f64 {
        1e9 / self.rate_hz
    }

    /// The same sensor with every noise term, jitter and quantisation turned off (rate and
    /// start time kept).
    pub fn noiseless(self) -> Self {
        Self {
            jitter_ns: 0.0,
            noise_density: 0.0,
            random_walk: 0.0,
            turn_on_bias: 0.0,
            resolution: 0.0,
            range: 0.0,
            ..self
        }
    }

    /// White-noise standard deviation of one sample at the nominal rate (σ·√rate), unit.
    pub fn white_sigma(&self) -> f64 {
        self.noise_density * self.rate_hz.sqrt()
    }
}

/// Named IMU models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
pub enum ImuPreset {
    /// A smartphone-grade MEMS IMU as in the Ricoh Theta / Android capture of the thesis:
    /// ~100 Hz gyro and accelerometer, 50 Hz magnetometer, Android-like timestamp jitter.
    /// Gyro 1.22e-4 rad/s/√Hz, accel 1.76e-3 m/s²/√Hz.
    #[default]
    PhoneGrade,
    /// Analog Devices ADIS16448 (the EuRoC MAV IMU), 200 Hz: gyro 1.70e-4 rad/s/√Hz, random
    /// walk 1.94e-5 rad/s²/√Hz; accel 2.0e-3 m/s²/√Hz, random walk 3.0e-3 m/s³/√Hz.
    Adis16448,
    /// A perfect IMU (no noise, no bias, no jitter, no quantisation) at 200 Hz: for ground
    /// truth and tests.
    Ideal,
}

impl ImuPreset {
    /// The IMU model of the preset.
    pub fn model(self) -> Imu {
        match self {
            // Densities from the issue; random walks, turn-on biases, resolutions and
            // ranges are typical of a consumer 6-axis MEMS part (e.g. Bosch BMI160 at
            // ±2000 °/s and ±8 g) with an AK09916-class magnetometer.
            ImuPreset::PhoneGrade => Imu {
                model_name: "phone-grade MEMS (PhoneGrade preset)".into(),
                gyro: SensorModel {
                    rate_hz: 100.0,
                    start_ns: 2_000_000,
                    jitter_ns: 100_000.0,
                    noise_density: 1.22e-4,
                    random_walk: 2.0e-5,
                    turn_on_bias: 5.0e-3,
                    resolution: 1.0642e-3,
                    range: 34.9,
                },
                accel: SensorModel {
                    rate_hz: 100.0,
                    start_ns: 0,
                    jitter_ns: 100_000.0,
                    noise_density: 1.76e-3,
                    random_walk: 4.0e-4,
                    turn_on_bias: 5.0e-2,
                    resolution: 2.394e-3,
                    range: 78.45,
                },
                mag: SensorModel {
                    rate_hz: 50.0,
                    start_ns: 7_000_000,
                    jitter_ns: 200_000.0,
                    noise_density: 0.06,
                    random_walk: 0.0,
                    turn_on_bias: 2.0,
                    resolution: 0.15,
                    range: 4912.0,
                },
                ..Imu::ideal()
            },
            // ADIS16448 datasheet: 0.04 °/s/LSB, ±1000 °/s; 0.833 mg/LSB, ±18 g;
            // 142.9 µgauss/LSB, ±1.9 gauss. Noise densities and random walks as EuRoC's
            // sensor.yaml (Kalibr) lists them.
            ImuPreset::Adis16448 => Imu {
                model_name: "Analog Devices ADIS16448 (Adis16448 preset)".into(),
                gyro: SensorModel {
                    rate_hz: 200.0,
                    start_ns: 0,
                    jitter_ns: 1_000.0,
                    noise_density: 1.70e-4,
                    random_walk: 1.94e-5,
                    turn_on_bias: 1.0e-3,
                    resolution: 6.9813e-4,
                    range: 17.45,
                },
                accel: SensorModel {
                    rate_hz: 200.0,
                    start_ns: 0,
                    jitter_ns: 1_000.0,
                    noise_density: 2.0e-3,
                    random_walk: 3.0e-3,
                    turn_on_bias: 2.0e-2,
                    resolution: 8.1689e-3,
                    range: 176.5,
                },
                mag: SensorModel {
                    rate_hz: 100.0,
                    start_ns: 0,
                    jitter_ns: 1_000.0,
                    noise_density: 0.01,
                    random_walk: 0.0,
                    turn_on_bias: 0.5,
                    resolution: 0.01429,
                    range: 190.0,
                },
                ..Imu::ideal()
            },
            ImuPreset::Ideal => Imu::ideal(),
        }
    }
}

/// An inertial measurement unit: three sensors, the world's gravity and magnetic field, and
/// its clock. Mounted on an agent with `MountedOn` + `MountPose`; its axes are the mount
/// frame (x forward, y left, z up, rotated by the mount's yaw).
#[derive(Component, Clone, Debug, PartialEq)]
pub struct Imu {
    /// Human-readable model name (written into the capture's `gyro_info` etc.).
    pub model_name: String,
    /// Gyroscope, rad/s.
    pub gyro: SensorModel,
    /// Accelerometer, m/s².
    pub accel: SensorModel,
    /// Magnetometer, µT.
    pub mag: SensorModel,
    /// Magnitude of gravity, m/s² (gravity points along −z of the world).
    pub gravity: f64,
    /// The constant Earth field in the world frame (x east, y north, z up), µT.
    pub magnetic_field: [f64; 3],
    /// Offset of the IMU's clock from simulated time, nanoseconds (timestamps are
    /// simulated time plus this).
    pub clock_offset_ns: i64,
}

/// Standard gravity, m/s².
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// A mid-latitude Earth field (48 µT, 60° inclination, declination 0): east 0, north 24,
/// up −41.6 µT.
pub const DEFAULT_MAGNETIC_FIELD: [f64; 3] = [0.0, 24.0, -41.569];

impl Imu {
    /// A perfect 200 Hz IMU.
    pub fn ideal() -> Self {
        Self {
            model_name: "ideal IMU (Ideal preset)".into(),
            gyro: SensorModel::ideal(200.0),
            accel: SensorModel::ideal(200.0),
            mag: SensorModel::ideal(200.0),
            gravity: STANDARD_GRAVITY,
            magnetic_field: DEFAULT_MAGNETIC_FIELD,
            clock_offset_ns: 0,
        }
    }

    /// The model of one sensor.
    pub fn sensor(&self, kind: SensorKind) -> &SensorModel {
        match kind {
            SensorKind::Gyroscope => &self.gyro,
            SensorKind::Accelerometer => &self.accel,
            SensorKind::Magnetometer => &self.mag,
        }
    }

    /// The model of one sensor, mutably.
    pub fn sensor_mut(&mut self, kind: SensorKind) -> &mut SensorModel {
        match kind {
            SensorKind::Gyroscope => &mut self.gyro,
            SensorKind::Accelerometer => &mut self.accel,
            SensorKind::Magnetometer => &mut self.mag,
        }
    }

    /// The same IMU with all noise, jitter and quantisation off.
    pub fn noiseless(mut self) -> Self {
        for k in SensorKind::ALL {
            let s = self.sensor_mut(k);
            *s = s.noiseless();
        }
        self
    }
}

/// Which agents carry the IMUs of one `imus` entry.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize, Default)]
pub enum MountTargets {
    /// Every agent.
    #[default]
    All,
    /// The agents with these ids (scene order, from 0).
    Agents(Vec<u32>),
}

/// Where the IMU sits on its agent, in the body frame (x forward, y left, z up).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountSpec {
    /// Offset from the body origin on the floor, metres.
    pub offset: (f32, f32, f32),
    /// Yaw of the IMU axes relative to the body, radians.
    pub yaw: f32,
}

impl Default for MountSpec {
    fn default() -> Self {
        Self {
            offset: (0.0, 0.0, 0.5),
            yaw: 0.0,
        }
    }
}

impl MountSpec {
    /// As a mount pose component.
    pub fn pose(&self) -> MountPose {
        MountPose {
            offset: glam::Vec3::new(self.offset.0, self.offset.1, self.offset.2),
            yaw: self.yaw,
        }
    }
}

/// Per-sensor overrides of a preset in a scene file; fields left out keep the preset's
/// value.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// Sample rate, Hz.
    pub rate: Option<f64>,
    /// First sample time after the start, nanoseconds.
    pub start_ns: Option<u64>,
    /// Timestamp jitter σ, nanoseconds.
    pub jitter_ns: Option<f64>,
    /// White-noise density, unit/√Hz.
    pub noise_density: Option<f64>,
    /// Bias random walk, unit/s/√Hz.
    pub random_walk: Option<f64>,
    /// Turn-on bias σ, unit.
    pub turn_on_bias: Option<f64>,
    /// Quantisation step, unit (0 = off).
    pub resolution: Option<f64>,
    /// Full-scale range, unit (0 = unlimited).
    pub range: Option<f64>,
}

impl SensorSpec {
    fn apply(&self, m: &mut SensorModel) {
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut m.rate_hz, self.rate);
        if let Some(s) = self.start_ns {
            m.start_ns = s;
        }
        set(&mut m.jitter_ns, self.jitter_ns);
        set(&mut m.noise_density, self.noise_density);
        set(&mut m.random_walk, self.random_walk);
        set(&mut m.turn_on_bias, self.turn_on_bias);
        set(&mut m.resolution, self.resolution);
        set(&mut m.range, self.range);
    }
}

/// One `imus` entry of a scene: a preset with overrides, mounted on some agents.
///
/// ```ron
/// imus: [(agents: All, preset: Adis16448, gyro: (rate: 400), accel: (rate: 400),
///         mount: (offset: (0.1, 0.0, 0.6), yaw: 0.0))]
/// ```
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuSpec {
    /// Which agents carry one.
    pub agents: MountTargets,
    /// The base model.
    pub preset: ImuPreset,
    /// `false` turns every noise term, jitter and quantisation off (rates kept).
    pub noise: bool,
    /// Gyroscope overrides.
    pub gyro: SensorSpec,
    /// Accelerometer overrides.
    pub accel: SensorSpec,
    /// Magnetometer overrides.
    pub mag: SensorSpec,
    /// Mounting pose on the agent.
    pub mount: MountSpec,
    /// World magnetic field (east, north, up), µT.
    pub magnetic_field: Option<(f64, f64, f64)>,
    /// Gravity magnitude, m/s².
    pub gravity: Option<f64>,
    /// Offset of the IMU clock from simulated time, nanoseconds.
    pub clock_offset_ns: i64,
}

impl Default for ImuSpec {
    fn default() -> Self {
        Self {
            agents: MountTargets::All,
            preset: ImuPreset::PhoneGrade,
            noise: true,
            gyro: SensorSpec::default(),
            accel: SensorSpec::default(),
            mag: SensorSpec::default(),
            mount: MountSpec::default(),
            magnetic_field: None,
            gravity: None,
            clock_offset_ns: 0,
        }
    }
}

impl ImuSpec {
    /// The IMU model this entry describes.
    pub fn model(&self) -> Imu {
        let mut imu = self.preset.model();
        self.gyro.apply(&mut imu.gyro);
        self.accel.apply(&mut imu.accel);
        self.mag.apply(&mut imu.mag);
        if let Some((x, y, z)) = self.magnetic_field {
            imu.magnetic_field = [x, y, z];
        }
        if let Some(g) = self.gravity {
            imu.gravity = g;
        }
        imu.clock_offset_ns = self.clock_offset_ns;
        if !self.noise {
            imu = imu.noiseless();
        }
        imu
    }

    fn sensor_spec(&self, kind: SensorKind) -> &SensorSpec {
        match kind {
            SensorKind::Gyroscope => &self.gyro,
            SensorKind::Accelerometer => &self.accel,
            SensorKind::Magnetometer => &self.mag,
        }
    }
}

/// Checks every `imus` entry of `scene` that does not need the map (rates, noise terms,
/// mount, gravity); agent ids are checked when the IMUs are spawned.
pub fn validate_imus(scene: &Scene) -> Result<(), SceneError> {
    for (i, spec) in scene.imus.iter().enumerate() {
        let imu = spec.model();
        for kind in SensorKind::ALL {
            let m = imu.sensor(kind);
            let given = spec.sensor_spec(kind);
            let field = |name: &str| {
                let set = match name {
                    "rate" => given.rate.is_some(),
                    "jitter_ns" => given.jitter_ns.is_some(),
                    "noise_density" => given.noise_density.is_some(),
                    "random_walk" => given.random_walk.is_some(),
                    "turn_on_bias" => given.turn_on_bias.is_some(),
                    "resolution" => given.resolution.is_some(),
                    _ => given.range.is_some(),
                };
                if set {
                    format!("imus[{i}].{}.{name}", kind.field())
                } else {
                    format!("imus[{i}].preset")
                }
            };
            if !(m.rate_hz.is_finite() && m.rate_hz >= 1.0 && m.rate_hz <= 100_000.0) {
                return Err(scene.error(
                    &field("rate"),
                    format!(
                        "the {} rate must be between 1 and 100000 Hz, found {}",
                        kind.field(),
                        m.rate_hz
                    ),
                    "use e.g. 100, 200 or 400 (Hz)",
                ));
            }
            let period = m.period_ns();
            if !(m.jitter_ns.is_finite() && m.jitter_ns >= 0.0 && m.jitter_ns <= period / 4.0) {
                return Err(scene.error(
                    &field("jitter_ns"),
                    format!(
                        "the {} timestamp jitter must be in [0, period/4 = {:.0}] ns, found {}",
                        kind.field(),
                        period / 4.0,
                        m.jitter_ns
                    ),
                    "use e.g. 100000 (0.1 ms) for a phone, 0 for a hardware-timed IMU",
                ));
            }
            for (name, v) in [
                ("noise_density", m.noise_density),
                ("random_walk", m.random_walk),
                ("turn_on_bias", m.turn_on_bias),
                ("resolution", m.resolution),
                ("range", m.range),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(scene.error(
                        &field(name),
                        format!(
                            "the {} {name} must be a finite number ≥ 0 ({}), found {v}",
                            kind.field(),
                            kind.unit()
                        ),
                        "use 0 to turn the term off",
                    ));
                }
            }
        }
        let (x, y, z) = spec.mount.offset;
        if ![x, y, z, spec.mount.yaw].iter().all(|v| v.is_finite()) {
            return Err(scene.error(
                &format!("imus[{i}].mount"),
                "the mount offset and yaw must be finite numbers",
                "use e.g. (offset: (0.0, 0.0, 0.5), yaw: 0.0) (metres, radians)",
            ));
        }
        if !(imu.gravity.is_finite() && imu.gravity >= 0.0) {
            return Err(scene.error(
                &format!("imus[{i}].gravity"),
                format!("gravity must be ≥ 0 m/s², found {}", imu.gravity),
                "use 9.80665",
            ));
        }
        if !imu.magnetic_field.iter().all(|v| v.is_finite()) {
            return Err(scene.error(
                &format!("imus[{i}].magnetic_field"),
                "the magnetic field must be finite",
                "use e.g. (0.0, 24.0, -41.6) (µT, east/north/up)",
            ));
        }
        if let MountTargets::Agents(list) = &spec.agents
            && list.is_empty()
        {
            return Err(scene.error(
                &format!("imus[{i}].agents"),
                "the agent list is empty",
                "list agent ids, e.g. Agents([0, 2]), or write All",
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_carry_the_issue_noise_densities() {
        let p = ImuPreset::PhoneGrade.model();
        assert_eq!(p.gyro.noise_density, 1.22e-4);
        assert_eq!(p.accel.noise_density, 1.76e-3);
        let a = ImuPreset::Adis16448.model();
        assert_eq!(a.gyro.noise_density, 1.70e-4);
        assert_eq!(a.gyro.random_walk, 1.94e-5);
        assert_eq!(a.accel.noise_density, 2.0e-3);
        assert_eq!(a.accel.random_walk, 3.0e-3);
    }

    #[test]
    fn overrides_apply_and_noise_off_clears_every_term() {
        let spec = ImuSpec {
            preset: ImuPreset::Adis16448,
            gyro: SensorSpec {
                rate: Some(400.0),
                ..Default::default()
            },
            noise: false,
            ..Default::default()
        };
        let m = spec.model();
        assert_eq!(m.gyro.rate_hz, 400.0);
        assert_eq!(m.accel.rate_hz, 200.0);
        for k in SensorKind::ALL {
            let s = m.sensor(k);
            assert_eq!(
                (s.noise_density, s.random_walk, s.turn_on_bias, s.jitter_ns),
                (0.0, 0.0, 0.0, 0.0)
            );
            assert_eq!((s.resolution, s.range), (0.0, 0.0));
        }
    }
}
