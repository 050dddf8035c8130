//! An estimated camera trajectory against the true one, scored as the TUM RGB-D benchmark and
//! `evo` score them: poses associated by timestamp, the estimate aligned to the truth by
//! Umeyama's least squares (Sim(3), SE(3) or not at all), then the absolute trajectory error
//! (ATE: the aligned positions' distances to the true ones) and the relative pose error per
//! stretch of path (RPE: how far the motion over each `delta` metres of the estimate is from
//! the true motion over the same frames).
//!
//! The conventions are evo's (1.38), so a figure here reads the same as `evo_ape tum GT EST -as`
//! and `evo_rpe tum GT EST -as --delta 1 --delta_unit m`:
//! - association: each stamp of the shorter trajectory (the estimate if they are as long) takes
//!   the nearest stamp of the other within `max_time_diff`;
//! - RPE pairs: from the first pose, the next pose whose path along the *estimate* since the
//!   last chosen one reaches `delta`, and so on (consecutive stretches, not all pairs); the
//!   error of a pair is the translation (and rotation) of `(Qᵢ⁻¹ Qⱼ)⁻¹ (Pᵢ⁻¹ Pⱼ)`, Q true, P
//!   estimated after the alignment;
//! - statistics: RMSE, mean, median, population standard deviation, min, max.

use glam::{DMat3, DMat4, DQuat, DVec3};
use nalgebra::{Matrix3, Vector3};
use panofleet_render::CameraPose;
use serde::Serialize;

/// How the estimate is brought onto the truth before the errors are taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Alignment {
    /// Rotation, translation and scale (monocular odometry has no metric scale).
    Sim3,
    /// Rotation and translation.
    Se3,
    /// None: the estimate as it is.
    None,
}

/// What [`evaluate_trajectory`] is asked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryOptions {
    /// How the estimate is aligned.
    pub alignment: Alignment,
    /// The largest time difference of an associated pair, seconds (evo's `--t_max_diff`).
    pub max_time_diff: f64,
    /// The stretch of path of the relative error, metres (evo's `--delta` in `m`).
    pub delta: f64,
}

impl Default for TrajectoryOptions {
    fn default() -> Self {
        Self {
            alignment: Alignment::Sim3,
            max_time_diff: 0.01,
            delta: 1.0,
        }
    }
}

/// Summary statistics of a list of errors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Root mean square.
    pub rmse: f64,
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl ErrorStats {
    /// The statistics of `errors` (`None` when there are none).
    pub fn of(errors: &[f64]) -> Option<Self> {
        if errors.is_empty() {
            return None;
        }
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
        let std = (errors.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / n).sqrt();
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[mid]
        } else {
            0.5 * (sorted[mid - 1] + sorted[mid])
        };
        Some(Self {
            rmse,
            mean,
            median,
            std,
            min: sorted[0],
            max: sorted[sorted.len() - 1],
        })
    }
}

/// The scores of one estimated trajectory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrajectoryReport {
    /// Poses of the estimate and of the truth as given.
    pub estimated_poses: usize,
    /// Poses of the truth as given.
    pub true_poses: usize,
    /// Pairs associated by timestamp (the poses scored).
    pub pairs: usize,
    /// The alignment applied.
    pub alignment: Alignment,
    /// The alignment's scale (1 unless Sim(3)).
    pub scale: f64,
    /// The truth's path length over the associated poses, metres.
    pub path_length: f64,
    /// Absolute trajectory error of the positions, metres.
    pub ate: ErrorStats,
    /// ATE RMSE as a share of the path length, percent.
    pub ate_rmse_percent_of_path: f64,
    /// The RPE's stretch of path, metres.
    pub delta: f64,
    /// Pairs of the relative error (0 when the estimate's path is shorter than two stretches).
    pub rpe_pairs: usize,
    /// Relative translation error per stretch, metres.
    pub rpe_translation: Option<ErrorStats>,
    /// Relative rotation error per stretch, degrees.
    pub rpe_rotation_deg: Option<ErrorStats>,
}

impl TrajectoryReport {
    /// A Markdown table of the scores.
    pub fn to_markdown(&self) -> String {
        let alignment = match self.alignment {
            Alignment::Sim3 => format!("Sim(3) (Umeyama), scale {:.4}", self.scale),
            Alignment::Se3 => "SE(3) (Umeyama)".into(),
            Alignment::None => "none".into(),
        };
        let row = |name: &str, s: &ErrorStats, unit: &str| {
            format!(
                "| {name} | **{:.4}** | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {unit} |\n",
                s.rmse, s.mean, s.median, s.std, s.min, s.max
            )
        };
        let mut md = format!(
            "{} associated poses ({} estimated, {} true), true path {:.3} m, alignment {alignment}\n\n\
             **ATE RMSE {:.4} m = {:.3} % of the path**\n\n\
             | error | RMSE | mean | median | std | min | max | unit |\n\
             |---|---:|---:|---:|---:|---:|---:|---|\n",
            self.pairs,
            self.estimated_poses,
            self.true_poses,
            self.path_length,
            self.ate.rmse,
            self.ate_rmse_percent_of_path
        );
        md += &row("ATE (position)", &self.ate, "m");
        match (&self.rpe_translation, &self.rpe_rotation_deg) {
            (Some(t), Some(r)) => {
                md += &row(
                    &format!(
                        "RPE translation per {} m ({} pairs)",
                        self.delta, self.rpe_pairs
                    ),
                    t,
                    "m",
                );
                md += &row(&format!("RPE rotation per {} m", self.delta), r, "°");
            }
            _ => {
                md += &format!(
                    "\nNo RPE: the estimate's path is shorter than two stretches of {} m.\n",
                    self.delta
                )
            }
        }
        md
    }
}

/// Why a trajectory could not be scored.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrajectoryError {
    /// Too few poses associate by time.
    #[error(
        "{pairs} poses associate within {max_time_diff} s (of {estimated} estimated and {truth} true); {fix}"
    )]
    TooFewPairs {
        /// Associated pairs.
        pairs: usize,
        /// Poses estimated.
        estimated: usize,
        /// Poses true.
        truth: usize,
        /// The time window used.
        max_time_diff: f64,
        /// What to do.
        fix: &'static str,
    },
    /// The positions do not fix an alignment (all at one place, or on one line for SE(3)/Sim(3)).
    #[error("the alignment is not defined: {0}")]
    Degenerate(String),
    /// A bad option.
    #[error("{0}")]
    Options(String),
}

/// Indices `(estimated, true)` of the poses that associate by time, evo's rule: each stamp of
/// the shorter list (the estimate if they are as long) takes the nearest stamp of the other,
/// if within `max_diff`.
pub fn associate(estimated: &[f64], truth: &[f64], max_diff: f64) -> Vec<(usize, usize)> {
    let estimate_is_short = estimated.len() <= truth.len();
    let (short, long) = if estimate_is_short {
        (estimated, truth)
    } else {
        (truth, estimated)
    };
    // Sorted stamps (the usual case) are searched by bisection; others by a linear scan. Both
    // take the first of equally near stamps.
    let sorted = long.windows(2).all(|w| w[0] <= w[1]);
    let mut pairs = Vec::new();
    for (i, &t) in short.iter().enumerate() {
        let mut best: Option<(usize, f64)> = None;
        let mut consider = |j: usize| {
            let d = (long[j] - t).abs();
            if best.is_none_or(|(_, b)| d < b) {
                best = Some((j, d));
            }
        };
        if sorted {
            let k = long.partition_point(|&u| u < t);
            if k > 0 {
                consider(k - 1);
            }
            if k < long.len() {
                consider(k);
            }
        } else {
            (0..long.len()).for_each(&mut consider);
        }
        if let Some((j, d)) = best
            && d <= max_diff
        {
            pairs.push(if estimate_is_short { (i, j) } else { (j, i) });
        }
    }
    pairs
}

/// Umeyama's least-squares similarity (1991) taking points `from` onto `to`: `(scale, rotation,
/// translation)` minimising Σ |toᵢ − (s R fromᵢ + t)|²; `with_scale` false fixes s = 1.
pub fn umeyama(
    from: &[DVec3],
    to: &[DVec3],
    with_scale: bool,
) -> Result<(f64, DMat3, DVec3), TrajectoryError> {
    let n = from.len();
    if n < 3 || n != to.len() {
        return Err(TrajectoryError::Degenerate(format!(
            "{n} point pairs; an alignment needs at least 3"
        )));
    }
    let mean = |p: &[DVec3]| p.iter().copied().sum::<DVec3>() / n as f64;
    let (mu_from, mu_to) = (mean(from), mean(to));
    let mut covariance = Matrix3::<f64>::zeros();
    let mut variance = 0.0;
    for (a, b) in from.iter().zip(to) {
        let (a, b) = (*a - mu_from, *b - mu_to);
        covariance += Vector3::new(b.x, b.y, b.z) * Vector3::new(a.x, a.y, a.z).transpose();
        variance += a.length_squared();
    }
    covariance /= n as f64;
    variance /= n as f64;
    if !(variance > 1e-18) {
        return Err(TrajectoryError::Degenerate(
            "the estimated positions are all at one place".into(),
        ));
    }
    let svd = covariance.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(TrajectoryError::Degenerate(
            "the cross-covariance has no singular value decomposition".into(),
        ));
    };
    let d = svd.singular_values;
    // A rank below 2 leaves a rotation about the points' line free.
    let mut sorted = [d[0], d[1], d[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if !(sorted[1] > 1e-12 * sorted[0].max(1e-300)) {
        return Err(TrajectoryError::Degenerate(
            "the positions lie on one line, so the rotation about it is free".into(),
        ));
    }
    let mut s = Matrix3::<f64>::identity();
    if (u.determinant() * v_t.determinant()) < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * v_t;
    let scale = if with_scale {
        (0..3).map(|k| d[k] * s[(k, k)]).sum::<f64>() / variance
    } else {
        1.0
    };
    let rotation = DMat3::from_cols_array(&[
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
        r[(0, 2)],
        r[(1, 2)],
        r[(2, 2)],
    ]);
    let translation = mu_to - scale * (rotation * mu_from);
    Ok((scale, rotation, translation))
}

/// Scores `estimated` against `truth` (timestamped camera-to-world poses, e.g. from
/// [`crate::capture::read_tum`]).
pub fn evaluate_trajectory(
    estimated: &[(f64, CameraPose)],
    truth: &[(f64, CameraPose)],
    options: &TrajectoryOptions,
) -> Result<TrajectoryReport, TrajectoryError> {
    if !(options.max_time_diff >= 0.0 && options.max_time_diff.is_finite()) {
        return Err(TrajectoryError::Options(format!(
            "the time window {} s must be a finite number ≥ 0",
            options.max_time_diff
        )));
    }
    if !(options.delta > 0.0 && options.delta.is_finite()) {
        return Err(TrajectoryError::Options(format!(
            "the RPE stretch {} m must be a finite number > 0",
            options.delta
        )));
    }
    let stamps = |t: &[(f64, CameraPose)]| t.iter().map(|p| p.0).collect::<Vec<_>>();
    let pairs = associate(&stamps(estimated), &stamps(truth), options.max_time_diff);
    let needed = if options.alignment == Alignment::None {
        1
    } else {
        3
    };
    if pairs.len() < needed {
        return Err(TrajectoryError::TooFewPairs {
            pairs: pairs.len(),
            estimated: estimated.len(),
            truth: truth.len(),
            max_time_diff: options.max_time_diff,
            fix: "check that both files stamp the same clock (seconds), or widen --max-time-diff",
        });
    }
    let est: Vec<DMat4> = pairs
        .iter()
        .map(|&(i, _)| estimated[i].1.camera_to_world)
        .collect();
    let gt: Vec<DMat4> = pairs
        .iter()
        .map(|&(_, j)| truth[j].1.camera_to_world)
        .collect();
    let position = |m: &DMat4| m.w_axis.truncate();
    let (scale, rotation, translation) = match options.alignment {
        Alignment::None => (1.0, DMat3::IDENTITY, DVec3::ZERO),
        a => umeyama(
            &est.iter().map(position).collect::<Vec<_>>(),
            &gt.iter().map(position).collect::<Vec<_>>(),
            a == Alignment::Sim3,
        )?,
    };
    // The estimate after the alignment: positions s R p + t, orientations R Rₚ.
    let aligned: Vec<DMat4> = est
        .iter()
        .map(|m| {
            let r = rotation * DMat3::from_mat4(*m);
            let p = scale * (rotation * position(m)) + translation;
            DMat4::from_cols(
                r.x_axis.extend(0.0),
                r.y_axis.extend(0.0),
                r.z_axis.extend(0.0),
                p.extend(1.0),
            )
        })
        .collect();
    let ate: Vec<f64> = aligned
        .iter()
        .zip(&gt)
        .map(|(a, g)| (position(a) - position(g)).length())
        .collect();
    let path_length: f64 = gt
        .windows(2)
        .map(|w| (position(&w[1]) - position(&w[0])).length())
        .sum();
    // RPE pairs: consecutive stretches of `delta` metres along the aligned estimate.
    let mut ids = vec![0usize];
    let mut travelled = 0.0;
    for k in 1..aligned.len() {
        travelled += (position(&aligned[k]) - position(&aligned[k - 1])).length();
        if travelled >= options.delta {
            ids.push(k);
            travelled = 0.0;
        }
    }
    let (mut rpe_t, mut rpe_r) = (Vec::new(), Vec::new());
    for w in ids.windows(2) {
        let (i, j) = (w[0], w[1]);
        let true_motion = gt[i].inverse() * gt[j];
        let estimated_motion = aligned[i].inverse() * aligned[j];
        let error = true_motion.inverse() * estimated_motion;
        rpe_t.push(position(&error).length());
        let q = DQuat::from_mat3(&DMat3::from_mat4(error)).normalize();
        rpe_r.push(2.0 * q.w.abs().min(1.0).acos().to_degrees());
    }
    let ate_stats = ErrorStats::of(&ate).expect("at least one pair");
    Ok(TrajectoryReport {
        estimated_poses: estimated.len(),
        true_poses: truth.len(),
        pairs: pairs.len(),
        alignment: options.alignment,
        scale,
        path_length,
        ate: ate_stats,
        ate_rmse_percent_of_path: if path_length > 0.0 {
            100.0 * ate_stats.rmse / path_length
        } else {
            f64::NAN
        },
        delta: options.delta,
        rpe_pairs: rpe_t.len(),
        rpe_translation: ErrorStats::of(&rpe_t),
        rpe_rotation_deg: ErrorStats::of(&rpe_r),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(p: DVec3, yaw: f64) -> CameraPose {
        CameraPose {
            camera_to_world: DMat4::from_rotation_translation(DQuat::from_rotation_z(yaw), p),
        }
    }

    /// A loop of radius 1.5 m at 1.4 m height with a little vertical wave, 200 poses at 8 Hz.
    fn truth() -> Vec<(f64, CameraPose)> {
        (0..200)
            .map(|k| {
                let a = k as f64 / 200.0 * std::f64::consts::TAU;
                let p = DVec3::new(1.5 * a.cos(), 1.5 * a.sin(), 1.4 + 0.1 * (3.0 * a).sin());
                (k as f64 / 8.0, pose(p, a))
            })
            .collect()
    }

    /// `truth` seen through a similarity: scale `s`, a rotation, a shift.
    fn transformed(t: &[(f64, CameraPose)], s: f64) -> Vec<(f64, CameraPose)> {
        let r = DQuat::from_euler(glam::EulerRot::ZYX, 0.7, -0.2, 0.3);
        let shift = DVec3::new(4.0, -2.0, 0.5);
        t.iter()
            .map(|(time, p)| {
                let m = p.camera_to_world;
                let q = r * DQuat::from_mat4(&m);
                let c = s * (r * m.w_axis.truncate()) + shift;
                (
                    *time,
                    CameraPose {
                        camera_to_world: DMat4::from_rotation_translation(q, c),
                    },
                )
            })
            .collect()
    }

    #[test]
    fn a_similar_copy_of_the_truth_has_no_error_after_sim3_and_some_after_se3() {
        let gt = truth();
        let est = transformed(&gt, 0.37);
        let r = evaluate_trajectory(&est, &gt, &TrajectoryOptions::default()).unwrap();
        assert_eq!(r.pairs, 200);
        assert!((r.scale - 1.0 / 0.37).abs() < 1e-9, "{}", r.scale);
        assert!(r.ate.rmse < 1e-9 && r.ate.max < 1e-9, "{:?}", r.ate);
        let rpe = r.rpe_translation.unwrap();
        assert!(rpe.max < 1e-9 && r.rpe_rotation_deg.unwrap().max < 1e-6);
        assert!((r.path_length - 9.42).abs() < 0.1, "{}", r.path_length);
        // Rigid alignment cannot undo the scale.
        let se3 = TrajectoryOptions {
            alignment: Alignment::Se3,
            ..Default::default()
        };
        let r = evaluate_trajectory(&est, &gt, &se3).unwrap();
        assert_eq!(r.scale, 1.0);
        assert!(r.ate.rmse > 0.5, "{:?}", r.ate);
    }

    #[test]
    fn a_known_offset_gives_its_ate_and_a_growing_drift_its_rpe() {
        let gt = truth();
        // Without alignment a constant 3 cm shift is a 3 cm ATE everywhere and no RPE.
        let shifted: Vec<_> = gt
            .iter()
            .map(|(t, p)| {
                let mut m = p.camera_to_world;
                m.w_axis.x += 0.03;
                (*t, CameraPose { camera_to_world: m })
            })
            .collect();
        let none = TrajectoryOptions {
            alignment: Alignment::None,
            ..Default::default()
        };
        let r = evaluate_trajectory(&shifted, &gt, &none).unwrap();
        assert!((r.ate.rmse - 0.03).abs() < 1e-12 && (r.ate.min - 0.03).abs() < 1e-12);
        assert!(r.rpe_translation.unwrap().max < 1e-12);
        // A scale error of 1 % over every metre is about 1 cm of RPE per metre, whatever the
        // alignment does to the whole.
        let stretched = transformed(&gt, 1.01);
        let r = evaluate_trajectory(&stretched, &gt, &none).unwrap();
        let rpe = r.rpe_translation.unwrap();
        assert!(r.rpe_pairs >= 8, "{}", r.rpe_pairs);
        assert!(rpe.median > 0.005 && rpe.median < 0.02, "{rpe:?}");
    }

    #[test]
    fn association_takes_the_nearest_stamp_within_the_window() {
        let est = [0.0, 1.0, 2.004, 3.5];
        let gt = [0.001, 0.999, 2.0, 3.0, 4.0];
        assert_eq!(associate(&est, &gt, 0.01), vec![(0, 0), (1, 1), (2, 2)]);
        // The longer estimate: the truth's stamps look for it.
        assert_eq!(
            associate(&gt, &est[..3], 0.01),
            vec![(0, 0), (1, 1), (2, 2)]
        );
        assert!(associate(&est, &gt, 0.0).is_empty());
        // Unsorted stamps find the same nearest ones by the scan.
        let shuffled = [3.0, 0.001, 4.0, 0.999, 2.0];
        assert_eq!(
            associate(&est, &shuffled, 0.01),
            vec![(0, 1), (1, 3), (2, 4)]
        );
    }

    #[test]
    fn degenerate_and_unmatched_trajectories_are_refused() {
        let gt = truth();
        let far: Vec<_> = gt.iter().map(|(t, p)| (t + 1000.0, *p)).collect();
        let e = evaluate_trajectory(&far, &gt, &TrajectoryOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("0 poses associate within 0.01 s"),
            "{e}"
        );
        let still: Vec<_> = gt
            .iter()
            .map(|(t, _)| (*t, pose(DVec3::ONE, 0.0)))
            .collect();
        let e = evaluate_trajectory(&still, &gt, &TrajectoryOptions::default()).unwrap_err();
        assert!(e.to_string().contains("all at one place"), "{e}");
        let line: Vec<_> = gt
            .iter()
            .enumerate()
            .map(|(k, (t, _))| (*t, pose(DVec3::new(k as f64, 0.0, 0.0), 0.0)))
            .collect();
        let e = evaluate_trajectory(&line, &line, &TrajectoryOptions::default()).unwrap_err();
        assert!(e.to_string().contains("one line"), "{e}");
        let bad = TrajectoryOptions {
            delta: 0.0,
            ..Default::default()
        };
        assert!(evaluate_trajectory(&gt, &gt, &bad).is_err());
    }
}
