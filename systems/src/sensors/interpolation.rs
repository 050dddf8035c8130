//! Two-stage interpolation of accelerometer and magnetometer samples onto gyroscope
//! timestamps, as the Theta-IMU / VideoIMUCapture pipeline does it (thesis §4.2): gyro
//! timestamps are the reference; the accelerometer is interpolated first, then the
//! magnetometer. A gyro sample older than the oldest queued accel or mag sample is dropped
//! (so the stream starts once all three sensors run); a gyro newer than the latest accel or
//! mag sample waits; a neighbour within 500 ns of the gyro time is taken as it is, otherwise
//! the two neighbours are interpolated linearly; queued samples older than the left
//! neighbour are discarded.

use std::collections::VecDeque;

/// Neighbours closer than this to the gyro time are used as they are, nanoseconds.
pub const INTERPOLATION_TOLERANCE_NS: i64 = 500;

/// One timestamped sensor reading: the three axes and the three axes of the bias it
/// contains (ground truth, like Android's uncalibrated sensors report an estimate).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TimedReading {
    /// Timestamp on the IMU clock, nanoseconds.
    pub time_ns: i64,
    /// Reading (x, y, z), sensor unit.
    pub value: [f64; 3],
    /// Bias contained in the reading, sensor unit.
    pub bias: [f64; 3],
}

/// Gyroscope, accelerometer and magnetometer at one gyro timestamp.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SyncedSample {
    /// The gyro timestamp, nanoseconds (IMU clock).
    pub time_ns: i64,
    /// Gyroscope, rad/s.
    pub gyro: [f64; 3],
    /// Gyroscope bias (drift), rad/s.
    pub gyro_bias: [f64; 3],
    /// Accelerometer at the gyro time, m/s².
    pub accel: [f64; 3],
    /// Accelerometer bias, m/s².
    pub accel_bias: [f64; 3],
    /// Magnetometer at the gyro time, µT.
    pub mag: [f64; 3],
    /// Magnetometer bias (hard iron), µT.
    pub mag_bias: [f64; 3],
}

/// The queues of the two-stage interpolation. Push samples of each sensor in time order
/// (the sensors may interleave in any way); [`ImuSynchronizer::drain`] emits every gyro
/// sample that can be synchronised so far.
#[derive(Clone, Debug, Default)]
pub struct ImuSynchronizer {
    gyro: VecDeque<TimedReading>,
    accel: VecDeque<TimedReading>,
    mag: VecDeque<TimedReading>,
    /// Gyro samples dropped because they were older than the oldest accel or mag sample.
    pub dropped_gyro: u64,
}

impl ImuSynchronizer {
    /// Queues a gyroscope sample.
    pub fn push_gyro(&mut self, r: TimedReading) {
        self.gyro.push_back(r);
    }

    /// Queues an accelerometer sample.
    pub fn push_accel(&mut self, r: TimedReading) {
        self.accel.push_back(r);
    }

    /// Queues a magnetometer sample.
    pub fn push_mag(&mut self, r: TimedReading) {
        self.mag.push_back(r);
    }

    /// Samples waiting in the (gyro, accel, mag) queues.
    pub fn queued(&self) -> (usize, usize, usize) {
        (self.gyro.len(), self.accel.len(), self.mag.len())
    }

    /// Synchronises every gyro sample it can and appends the results to `out`.
    pub fn drain(&mut self, out: &mut Vec<SyncedSample>) {
        while let Some(g) = self.gyro.front().copied() {
            if self.accel.len() < 2 || self.mag.len() < 2 {
                return;
            }
            let t = g.time_ns;
            if t < self.accel[0].time_ns || t < self.mag[0].time_ns {
                self.gyro.pop_front();
                self.dropped_gyro += 1;
                continue;
            }
            if t > self.accel[self.accel.len() - 1].time_ns
                || t > self.mag[self.mag.len() - 1].time_ns
            {
                return;
            }
            let a = interpolate_at(&mut self.accel, t);
            let m = interpolate_at(&mut self.mag, t);
            self.gyro.pop_front();
            out.push(SyncedSample {
                time_ns: t,
                gyro: g.value,
                gyro_bias: g.bias,
                accel: a.value,
                accel_bias: a.bias,
                mag: m.value,
                mag_bias: m.bias,
            });
        }
    }
}

/// The reading of `queue` at time `t` (front ≤ t ≤ back), then drops the entries older than
/// the left neighbour.
fn interpolate_at(queue: &mut VecDeque<TimedReading>, t: i64) -> TimedReading {
    // Left: the last sample at or before t; right: the first after it.
    let right_index = queue.partition_point(|r| r.time_ns <= t);
    let left_index = right_index - 1;
    let left = queue[left_index];
    let result = if t - left.time_ns <= INTERPOLATION_TOLERANCE_NS {
        left
    } else {
        let right = queue[right_index];
        if right.time_ns - t <= INTERPOLATION_TOLERANCE_NS {
            right
        } else {
            let ratio = (t - left.time_ns) as f64 / (right.time_ns - left.time_ns) as f64;
            let lerp = |a: [f64; 3], b: [f64; 3]| {
                [
                    a[0] + (b[0] - a[0]) * ratio,
                    a[1] + (b[1] - a[1]) * ratio,
                    a[2] + (b[2] - a[2]) * ratio,
                ]
            };
            TimedReading {
                time_ns: t,
                value: lerp(left.value, right.value),
                bias: lerp(left.bias, right.bias),
            }
        }
    };
    queue.drain(..left_index);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(t: i64, v: f64) -> TimedReading {
        TimedReading {
            time_ns: t,
            value: [v, 2.0 * v, -v],
            bias: [0.0; 3],
        }
    }

    #[test]
    fn gyro_before_all_sensors_run_is_dropped_and_stream_starts_at_common_time() {
        let mut s = ImuSynchronizer::default();
        for t in [0, 10_000, 20_000, 30_000] {
            s.push_gyro(r(t, 0.0));
        }
        for t in [5_000, 15_000, 25_000, 35_000] {
            s.push_accel(r(t, t as f64));
        }
        for t in [12_000, 22_000, 32_000] {
            s.push_mag(r(t, t as f64));
        }
        let mut out = Vec::new();
        s.drain(&mut out);
        // 0 and 10 000 are older than the first mag sample (12 000): dropped.
        assert_eq!(s.dropped_gyro, 2);
        let times: Vec<i64> = out.iter().map(|o| o.time_ns).collect();
        assert_eq!(times, vec![20_000, 30_000]);
        // Linear interpolation between the neighbours.
        assert!((out[0].accel[0] - 20_000.0).abs() < 1e-9);
        assert!((out[0].mag[1] - 40_000.0).abs() < 1e-9);
    }

    #[test]
    fn neighbour_within_500_ns_is_taken_as_is() {
        let mut s = ImuSynchronizer::default();
        s.push_gyro(r(10_400, 0.0));
        s.push_gyro(r(19_600, 0.0));
        for (t, v) in [(10_000, 1.0), (20_000, 5.0)] {
            s.push_accel(r(t, v));
            s.push_mag(r(t, v));
        }
        let mut out = Vec::new();
        s.drain(&mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].accel[0], 1.0, "left neighbour 400 ns away");
        assert_eq!(out[1].accel[0], 5.0, "right neighbour 400 ns away");
    }

    #[test]
    fn gyro_newer_than_latest_accel_waits_for_it() {
        let mut s = ImuSynchronizer::default();
        for (t, v) in [(0, 0.0), (10_000, 1.0)] {
            s.push_accel(r(t, v));
            s.push_mag(r(t, v));
        }
        s.push_gyro(r(15_000, 0.0));
        let mut out = Vec::new();
        s.drain(&mut out);
        assert!(out.is_empty());
        assert_eq!(s.queued().0, 1);
        s.push_accel(r(20_000, 2.0));
        s.push_mag(r(20_000, 2.0));
        s.drain(&mut out);
        assert_eq!(out.len(), 1);
        assert!((out[0].accel[0] - 1.5).abs() < 1e-12);
        // Consumed samples older than the left neighbour are gone.
        assert_eq!(s.queued(), (0, 2, 2));
    }
}
