//! Frame–IMU time synchronisation (thesis §4.3 and beyond it): the thesis adds a start
//! offset t_s to the video's relative frame timestamps, read off the IMU plot by hand; here
//! t_s is estimated automatically. A pure rotation about the vertical is a horizontal
//! circular shift of an ERP, so phase correlation of consecutive frames gives the yaw change
//! between them; t_s is the shift of the video clock that best correlates those yaw changes
//! with the gyroscope's yaw rate integrated over the same intervals.

use crate::fft::{Complex, Fft};

/// Why an offset could not be estimated.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum SyncError {
    /// Fewer than three frame pairs.
    #[error(
        "{0} frame pairs are too few to estimate the time offset; record at least 3 (better 30+) frames"
    )]
    TooFewFrames(usize),
    /// Fewer than two gyro samples.
    #[error("the recording has {0} gyro samples; at least 2 are needed")]
    TooFewGyroSamples(usize),
    /// The camera never turns, so rotation carries no timing information.
    #[error(
        "the camera hardly turns (yaw changes between frames have RMS {rms:.2e} rad); the offset is not observable from rotation — record a robot that turns (e.g. robot model DifferentialDrive)"
    )]
    NoRotation {
        /// RMS of the measured yaw changes, radians.
        rms: f64,
    },
    /// The gyro hardly turns.
    #[error(
        "the gyro sees hardly any rotation (largest yaw rate {peak:.3} rad/s above its median); the offset is not observable from rotation — record a robot that turns (e.g. robot model DifferentialDrive)"
    )]
    GyroStill {
        /// Largest |rate − median rate|, rad/s.
        peak: f64,
    },
    /// The best offset explains the frames poorly.
    #[error(
        "no offset makes the frames' yaw changes match the gyro (best correlation {correlation:.3} < {MIN_CORRELATION}); the video shows little rotation or too much parallax"
    )]
    Unreliable {
        /// The best correlation found.
        correlation: f64,
    },
    /// No offset keeps every frame inside the gyro recording.
    #[error(
        "the frames span {frames_s:.3} s but the gyro only {gyro_s:.3} s (within the search range); the offset cannot be searched"
    )]
    EmptySearchRange {
        /// Duration of the frames, seconds.
        frames_s: f64,
        /// Duration of the gyro samples, seconds.
        gyro_s: f64,
    },
    /// Frame sizes differ.
    #[error(
        "frame {index} is {got} pixels wide, the first frame {expected}; all ERP frames must have one size"
    )]
    SizeMismatch {
        /// Frame index.
        index: usize,
        /// Its width.
        got: usize,
        /// The first frame's width.
        expected: usize,
    },
}

/// Below this normalised cross-correlation at the best offset the estimate is refused.
pub const MIN_CORRELATION: f64 = 0.8;

/// Below this peak yaw rate (rad/s, about the median) the gyro is taken as still.
pub const MIN_GYRO_RATE: f64 = 0.05;

/// Settings of the ERP phase correlation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseCorrelationConfig {
    /// Rows within this latitude of the horizon are used, radians (floor and ceiling close
    /// to the robot move most under translation).
    pub latitude_band: f64,
    /// Consecutive rows averaged into one before the transform.
    pub row_block: usize,
    /// Columns are averaged in pairs until the width is at most this.
    pub max_width: usize,
}

impl Default for PhaseCorrelationConfig {
    fn default() -> Self {
        Self {
            latitude_band: 50f64.to_radians(),
            row_block: 4,
            max_width: 1024,
        }
    }
}

/// The row spectra of one ERP frame (luminance, the rows of the latitude band, averaged in
/// blocks, columns downsampled).
#[derive(Clone, Debug)]
pub struct ErpSpectrum {
    width: usize,
    rows: Vec<Vec<Complex>>,
}

impl ErpSpectrum {
    /// Width of the transformed rows, pixels.
    pub fn width(&self) -> usize {
        self.width
    }
}

/// The yaw change between two ERP frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawShift {
    /// Rotation of the camera about its vertical from the first frame to the second,
    /// radians, counter-clockwise seen from above (the content moves right), in (−π, π].
    pub yaw: f64,
    /// The same as a horizontal shift of the second frame's content, pixels of the
    /// original width.
    pub shift_px: f64,
    /// Height of the phase-correlation peak, 0…1 (1: a perfect circular shift).
    pub peak: f64,
}

/// Phase correlation of ERP frames for horizontal shifts.
#[derive(Clone, Debug)]
pub struct YawCorrelator {
    config: PhaseCorrelationConfig,
    width: usize,
    height: usize,
    factor: usize,
    fft: Fft,
}

impl YawCorrelator {
    /// A correlator for ERP frames of `width × height` pixels.
    pub fn new(width: usize, height: usize, config: PhaseCorrelationConfig) -> Self {
        let mut factor = 1;
        while width / factor > config.max_width.max(8) && (width / factor).is_multiple_of(2) {
            factor *= 2;
        }
        Self {
            config,
            width,
            height,
            factor,
            fft: Fft::new(width / factor),
        }
    }

    /// The width rows are transformed at, pixels.
    pub fn transform_width(&self) -> usize {
        self.width / self.factor
    }

    /// The row spectra of an 8-bit RGB ERP frame (row-major, 3 bytes per pixel).
    pub fn spectrum(&self, rgb: &[u8]) -> ErpSpectrum {
        let (w, h) = (self.width, self.height);
        assert_eq!(rgb.len(), w * h * 3, "an ERP frame of {w}×{h} RGB pixels");
        let tw = self.transform_width();
        let band_rows: Vec<usize> = (0..h)
            .filter(|&r| {
                let lat = (0.5 - (r as f64 + 0.5) / h as f64) * std::f64::consts::PI;
                lat.abs() <= self.config.latitude_band
            })
            .collect();
        let block = self.config.row_block.max(1);
        let profiles: Vec<Vec<f64>> = band_rows
            .chunks(block)
            .map(|rows| {
                let mut p = vec![0.0; tw];
                for &r in rows {
                    let line = &rgb[r * w * 3..(r + 1) * w * 3];
                    for (c, px) in line.chunks_exact(3).enumerate() {
                        let y = 0.299 * px[0] as f64 + 0.587 * px[1] as f64 + 0.114 * px[2] as f64;
                        p[c / self.factor] += y;
                    }
                }
                p
            })
            .collect();
        // Two real rows per complex transform: z = a + i·b.
        let mut scratch = Vec::new();
        let mut rows = Vec::with_capacity(profiles.len());
        for pair in profiles.chunks(2) {
            let mut z: Vec<Complex> = (0..tw)
                .map(|c| Complex::new(pair[0][c], pair.get(1).map_or(0.0, |b| b[c])))
                .collect();
            self.fft.forward(&mut z, &mut scratch);
            let (mut a, mut b) = (Vec::with_capacity(tw), Vec::with_capacity(tw));
            for k in 0..tw {
                let zk = z[k];
                let zn = z[(tw - k) % tw].conj();
                a.push(zk.plus(zn).scale(0.5));
                // (zk − zn) / 2i
                let d = zk.minus(zn);
                b.push(Complex::new(d.im * 0.5, -d.re * 0.5));
            }
            rows.push(a);
            if pair.len() == 2 {
                rows.push(b);
            }
        }
        ErpSpectrum { width: tw, rows }
    }

    /// The yaw change from frame `a` to frame `b`.
    pub fn yaw_between(&self, a: &ErpSpectrum, b: &ErpSpectrum) -> YawShift {
        let n = a.width;
        assert_eq!(n, b.width, "spectra of one correlator");
        let mut cross = vec![Complex::default(); n];
        for (ra, rb) in a.rows.iter().zip(&b.rows) {
            for k in 1..n {
                cross[k] = cross[k].plus(ra[k].conj().times(rb[k]));
            }
        }
        let largest = cross.iter().map(|c| c.abs()).fold(0.0, f64::max);
        for c in cross.iter_mut() {
            let m = c.abs();
            *c = if m > largest * 1e-6 && m > 0.0 {
                c.scale(1.0 / m)
            } else {
                Complex::default()
            };
        }
        let mut scratch = Vec::new();
        self.fft.inverse(&mut cross, &mut scratch);
        let r: Vec<f64> = cross.iter().map(|c| c.re).collect();
        let (p, peak) =
            r.iter().enumerate().fold(
                (0, f64::MIN),
                |best, (i, &v)| if v > best.1 { (i, v) } else { best },
            );
        let left = r[(p + n - 1) % n];
        let right = r[(p + 1) % n];
        let denom = left - 2.0 * peak + right;
        let delta = if denom < 0.0 {
            (0.5 * (left - right) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let mut shift = p as f64 + delta;
        if shift > n as f64 / 2.0 {
            shift -= n as f64;
        }
        let yaw = shift * std::f64::consts::TAU / n as f64;
        YawShift {
            yaw,
            shift_px: shift * self.factor as f64,
            peak: peak * n as f64 / (n - 1).max(1) as f64,
        }
    }
}

/// The measured rotation between two consecutive frames, on the video clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRotation {
    /// Video time of the first frame, nanoseconds.
    pub t0_ns: i64,
    /// Video time of the second frame, nanoseconds.
    pub t1_ns: i64,
    /// Yaw change, radians (counter-clockwise from above).
    pub yaw: f64,
    /// Phase-correlation peak height.
    pub peak: f64,
}

/// The estimated offset t_s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetEstimate {
    /// t_s: add it to a video timestamp to get the IMU time, nanoseconds.
    pub offset_ns: i64,
    /// Normalised cross-correlation of measured and gyro-predicted yaw changes at t_s.
    pub correlation: f64,
    /// RMS of (measured − predicted) yaw changes at t_s, radians.
    pub residual_rms: f64,
    /// Frame pairs used.
    pub pairs: usize,
    /// The second-best correlation peak at least one frame interval away (how unique the
    /// answer is).
    pub runner_up: f64,
}

/// Where t_s is searched, nanoseconds (the whole range where all frames fall inside the
/// gyro recording when `None`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct OffsetSearch {
    /// Smallest offset tried.
    pub min_ns: Option<i64>,
    /// Largest offset tried.
    pub max_ns: Option<i64>,
}

/// Integrated gyro yaw: Θ(t) = ∫ω dt of the piecewise-linear rate through the samples.
struct YawIntegral<'a> {
    t: Vec<f64>,
    rate: &'a [(i64, f64)],
    theta: Vec<f64>,
}

impl<'a> YawIntegral<'a> {
    fn new(rate: &'a [(i64, f64)]) -> Self {
        let t0 = rate[0].0;
        let t: Vec<f64> = rate.iter().map(|s| (s.0 - t0) as f64 * 1e-9).collect();
        let mut theta = vec![0.0; rate.len()];
        for j in 1..rate.len() {
            theta[j] = theta[j - 1] + 0.5 * (rate[j - 1].1 + rate[j].1) * (t[j] - t[j - 1]);
        }
        Self { t, rate, theta }
    }

    /// Θ at `t_ns` (IMU clock), or `None` outside the samples.
    fn at(&self, t_ns: f64) -> Option<f64> {
        let t = (t_ns - self.rate[0].0 as f64) * 1e-9;
        let last = *self.t.last()?;
        if !(0.0..=last).contains(&t) {
            return None;
        }
        let j = self
            .t
            .partition_point(|&x| x <= t)
            .clamp(1, self.t.len() - 1)
            - 1;
        let h = self.t[j + 1] - self.t[j];
        let tau = t - self.t[j];
        let (w0, w1) = (self.rate[j].1, self.rate[j + 1].1);
        Some(self.theta[j] + w0 * tau + (w1 - w0) * tau * tau / (2.0 * h.max(1e-15)))
    }
}

fn correlation(measured: &[f64], predicted: &[f64]) -> f64 {
    let n = measured.len() as f64;
    let mm = measured.iter().sum::<f64>() / n;
    let mp = predicted.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in measured.iter().zip(predicted) {
        sxy += (x - mm) * (y - mp);
        sxx += (x - mm) * (x - mm);
        syy += (y - mp) * (y - mp);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        return -1.0;
    }
    sxy / (sxx * syy).sqrt()
}

/// Estimates t_s from the yaw changes between consecutive frames (video clock) and the gyro
/// rate about the camera's vertical axis, `(time_ns, rad/s)` on the IMU clock in time order:
/// the offset maximising the normalised cross-correlation between each measured yaw change
/// and the gyro yaw integrated over the same interval shifted by t_s. A grid search (step a
/// quarter of the median frame interval) finds the peak, golden-section refinement places it
/// to well under a microsecond.
pub fn estimate_time_offset(
    rotations: &[FrameRotation],
    gyro_rate: &[(i64, f64)],
    search: OffsetSearch,
) -> Result<OffsetEstimate, SyncError> {
    if rotations.len() < 3 {
        return Err(SyncError::TooFewFrames(rotations.len()));
    }
    if gyro_rate.len() < 2 {
        return Err(SyncError::TooFewGyroSamples(gyro_rate.len()));
    }
    let measured: Vec<f64> = rotations.iter().map(|r| r.yaw).collect();
    let rms = (measured.iter().map(|y| y * y).sum::<f64>() / measured.len() as f64).sqrt();
    let mean = measured.iter().sum::<f64>() / measured.len() as f64;
    let spread =
        (measured.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / measured.len() as f64).sqrt();
    if spread < 1e-4 {
        return Err(SyncError::NoRotation { rms });
    }
    let mut rates: Vec<f64> = gyro_rate.iter().map(|g| g.1).collect();
    rates.sort_by(f64::total_cmp);
    let median = rates[rates.len() / 2];
    let peak = gyro_rate
        .iter()
        .map(|g| (g.1 - median).abs())
        .fold(0.0, f64::max);
    if peak < MIN_GYRO_RATE {
        return Err(SyncError::GyroStill { peak });
    }
    let integral = YawIntegral::new(gyro_rate);
    let first = rotations
        .iter()
        .map(|r| r.t0_ns.min(r.t1_ns))
        .min()
        .unwrap_or(0);
    let last = rotations
        .iter()
        .map(|r| r.t0_ns.max(r.t1_ns))
        .max()
        .unwrap_or(0);
    let g0 = gyro_rate[0].0;
    let g1 = gyro_rate[gyro_rate.len() - 1].0;
    let lo = (g0 - first).max(search.min_ns.unwrap_or(i64::MIN));
    let hi = (g1 - last).min(search.max_ns.unwrap_or(i64::MAX));
    if lo > hi {
        return Err(SyncError::EmptySearchRange {
            frames_s: (last - first) as f64 * 1e-9,
            gyro_s: (g1 - g0) as f64 * 1e-9,
        });
    }
    let mut predicted = vec![0.0; rotations.len()];
    let mut score = |s: f64| -> f64 {
        for (p, r) in predicted.iter_mut().zip(rotations) {
            match (
                integral.at(r.t0_ns as f64 + s),
                integral.at(r.t1_ns as f64 + s),
            ) {
                (Some(a), Some(b)) => *p = b - a,
                _ => return -2.0,
            }
        }
        correlation(&measured, &predicted)
    };
    let mut intervals: Vec<i64> = rotations
        .iter()
        .map(|r| (r.t1_ns - r.t0_ns).abs())
        .collect();
    intervals.sort_unstable();
    let frame_interval = intervals[intervals.len() / 2].max(1) as f64;
    let step = (frame_interval / 4.0).max(1_000.0);
    let count = (((hi - lo) as f64 / step).floor() as usize).min(10_000_000);
    let mut grid: Vec<(f64, f64)> = Vec::with_capacity(count + 2);
    for i in 0..=count {
        let s = lo as f64 + i as f64 * step;
        grid.push((s, score(s)));
    }
    grid.push((hi as f64, score(hi as f64)));
    let (best_s, _) = grid
        .iter()
        .copied()
        .fold((lo as f64, f64::MIN), |b, c| if c.1 > b.1 { c } else { b });
    let runner_up = grid
        .iter()
        .filter(|(s, _)| (s - best_s).abs() > frame_interval)
        .map(|g| g.1)
        .fold(-1.0, f64::max);
    // Golden-section search for the maximum within one grid step either side.
    let (mut a, mut b) = (
        (best_s - step).max(lo as f64),
        (best_s + step).min(hi as f64),
    );
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - phi * (b - a);
    let mut d = a + phi * (b - a);
    let (mut fc, mut fd) = (score(c), score(d));
    while b - a > 10.0 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = score(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = score(d);
        }
    }
    let s = 0.5 * (a + b);
    let corr = score(s);
    if corr.is_nan() || corr < MIN_CORRELATION {
        return Err(SyncError::Unreliable { correlation: corr });
    }
    let residual_rms = (measured
        .iter()
        .zip(&predicted)
        .map(|(m, p)| (m - p).powi(2))
        .sum::<f64>()
        / measured.len() as f64)
        .sqrt();
    Ok(OffsetEstimate {
        offset_ns: s.round() as i64,
        correlation: corr,
        residual_rms,
        pairs: rotations.len(),
        runner_up,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A panorama of the world seen from a camera with yaw `yaw`: a broadband texture that
    /// is a fixed function of world azimuth α = yaw − longitude (48 frequencies with fixed
    /// pseudo-random phases and 1/f amplitudes), each tilted a little with latitude.
    pub(crate) fn synthetic_erp(width: usize, height: usize, yaw: f64) -> Vec<u8> {
        const F: usize = 48;
        let freq = |f: usize| (f + 1) as f64;
        // sin(fα + φ + g·lat) = sin(fα + φ)·cos(g·lat) + cos(fα + φ)·sin(g·lat)
        let cols: Vec<[(f64, f64); F]> = (0..width)
            .map(|c| {
                let lon = ((c as f64 + 0.5) / width as f64 - 0.5) * std::f64::consts::TAU;
                let a = yaw - lon;
                std::array::from_fn(|f| {
                    let phase = (freq(f) * 12.9898).sin() * 43758.5453;
                    let (s, c) = (freq(f) * a + phase).sin_cos();
                    (90.0 / freq(f) * s, 90.0 / freq(f) * c)
                })
            })
            .collect();
        let mut rgb = Vec::with_capacity(width * height * 3);
        for r in 0..height {
            let lat = (0.5 - (r as f64 + 0.5) / height as f64) * std::f64::consts::PI;
            let rows: [(f64, f64); F] =
                std::array::from_fn(|f| ((freq(f) * 0.37).sin() * 2.0 * lat).sin_cos());
            for col in &cols {
                let v = 128.0
                    + col
                        .iter()
                        .zip(&rows)
                        .map(|(c, r)| c.0 * r.1 + c.1 * r.0)
                        .sum::<f64>();
                let v = v.clamp(0.0, 255.0) as u8;
                rgb.extend_from_slice(&[v, v / 2 + 40, 255 - v]);
            }
        }
        rgb
    }

    #[test]
    fn phase_correlation_finds_a_pure_yaw_rotation_to_a_fraction_of_a_pixel() {
        let (w, h) = (480, 240);
        let corr = YawCorrelator::new(w, h, PhaseCorrelationConfig::default());
        let base = corr.spectrum(&synthetic_erp(w, h, 0.3));
        for dyaw in [0.0, 0.05, -0.2, 0.6137, -1.9, 3.0] {
            let s = corr.spectrum(&synthetic_erp(w, h, 0.3 + dyaw));
            let m = corr.yaw_between(&base, &s);
            let pixel = std::f64::consts::TAU / w as f64;
            assert!(
                (m.yaw - dyaw).abs() < 0.3 * pixel,
                "Δyaw {dyaw}: measured {} ({} px off)",
                m.yaw,
                (m.yaw - dyaw) / pixel
            );
            assert!(m.peak > 0.3, "peak {}", m.peak);
        }
    }

    #[test]
    fn odd_widths_and_downsampling_keep_the_sign_and_size() {
        let (w, h) = (1500, 750);
        let corr = YawCorrelator::new(
            w,
            h,
            PhaseCorrelationConfig {
                max_width: 400,
                ..Default::default()
            },
        );
        assert_eq!(corr.transform_width(), 375);
        let a = corr.spectrum(&synthetic_erp(w, h, 0.0));
        let b = corr.spectrum(&synthetic_erp(w, h, 0.25));
        let m = corr.yaw_between(&a, &b);
        assert!((m.yaw - 0.25).abs() < 0.01, "{}", m.yaw);
        assert!((m.shift_px - 0.25 / std::f64::consts::TAU * w as f64).abs() < 2.0);
    }

    /// Yaw of a camera turning with a smooth, irregular profile, and its rate.
    fn yaw_profile(t: f64) -> (f64, f64) {
        let y = 0.8 * (0.9 * t).sin() + 0.5 * (2.3 * t + 1.0).sin() + 0.1 * t;
        let r = 0.72 * (0.9 * t).cos() + 1.15 * (2.3 * t + 1.0).cos() + 0.1;
        (y, r)
    }

    #[test]
    fn time_offset_is_recovered_from_gyro_and_frame_yaw_changes() {
        let true_offset: i64 = 2_345_678_901;
        let gyro: Vec<(i64, f64)> = (0..200 * 30)
            .map(|k| {
                let t = k as i64 * 5_000_000;
                (t, yaw_profile(t as f64 * 1e-9).1)
            })
            .collect();
        let fps = 15.0;
        let (w, h) = (360, 180);
        let corr = YawCorrelator::new(w, h, PhaseCorrelationConfig::default());
        let frames: Vec<(i64, ErpSpectrum)> = (0..120)
            .map(|i| {
                let video_t = (i as f64 * 1e9 / fps).round() as i64;
                let imu_t = (video_t + true_offset) as f64 * 1e-9;
                (
                    video_t,
                    corr.spectrum(&synthetic_erp(w, h, yaw_profile(imu_t).0)),
                )
            })
            .collect();
        let rotations: Vec<FrameRotation> = frames
            .windows(2)
            .map(|p| {
                let m = corr.yaw_between(&p[0].1, &p[1].1);
                FrameRotation {
                    t0_ns: p[0].0,
                    t1_ns: p[1].0,
                    yaw: m.yaw,
                    peak: m.peak,
                }
            })
            .collect();
        let est = estimate_time_offset(&rotations, &gyro, OffsetSearch::default()).unwrap();
        let err = (est.offset_ns - true_offset).abs();
        assert!(err < 1_000_000, "t_s error {err} ns ({est:?})");
        assert!(est.correlation > 0.99, "{est:?}");
        assert!(est.runner_up < est.correlation);
    }

    #[test]
    fn a_camera_that_never_turns_is_reported_not_guessed() {
        let rotations: Vec<FrameRotation> = (0..10)
            .map(|i| FrameRotation {
                t0_ns: i * 100,
                t1_ns: (i + 1) * 100,
                yaw: 0.0,
                peak: 1.0,
            })
            .collect();
        let gyro = vec![(0, 0.0), (10_000, 0.0)];
        assert!(matches!(
            estimate_time_offset(&rotations, &gyro, OffsetSearch::default()),
            Err(SyncError::NoRotation { .. })
        ));
    }
}
