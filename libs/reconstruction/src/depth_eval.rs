//! Estimated depth against the true depth on the same pixels (`panofleet eval-depth`):
//! completeness (the share of pixels with a true depth that were given one), AbsRel, RMSE and
//! δ < 1.25 on the pixels given one — overall and per surface kind from the labels (walls,
//! floor, ceiling, furniture), so that the hard part (plain walls) stays visible. The
//! estimator reads only what it reads (stereo: colour and poses); the truth is read here only
//! to score it.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use panofleet_engine::resources::Parallelism;
use panofleet_render::SemanticLabel;
use serde::Serialize;

use crate::capture::writer::write_depth_png;
use crate::capture::{DatasetError, Sequence};
use crate::depth::DepthEstimator;
use crate::frame::{FrameKey, PosedImage};

/// The name of a label byte (`wall`), or `label N` for a byte no label has.
fn label_name(label: u8) -> String {
    SemanticLabel::ALL
        .iter()
        .find(|l| **l as u8 == label)
        .map_or_else(|| format!("label {label}"), |l| l.name().to_string())
}

/// Running sums of one set of pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DepthScore {
    /// Pixels with a true depth.
    pub pixels: u64,
    /// Of those, pixels given a depth.
    pub given: u64,
    abs_rel: f64,
    squared: f64,
    within: u64,
}

impl DepthScore {
    /// Adds one pixel (`truth` > 0 and finite; `estimate` 0 = none).
    #[inline]
    pub fn add(&mut self, estimate: f32, truth: f32) {
        self.pixels += 1;
        if estimate > 0.0 && estimate.is_finite() {
            self.given += 1;
            let (e, t) = (estimate as f64, truth as f64);
            self.abs_rel += (e - t).abs() / t;
            self.squared += (e - t) * (e - t);
            self.within += u64::from((e / t).max(t / e) < 1.25);
        }
    }

    /// The metrics, `None` where no pixel was given a depth.
    pub fn metrics(&self) -> DepthMetrics {
        let given = self.given as f64;
        let on_given = |v: f64| (self.given > 0).then(|| v / given);
        DepthMetrics {
            pixels: self.pixels,
            completeness: if self.pixels > 0 {
                given / self.pixels as f64
            } else {
                0.0
            },
            abs_rel: on_given(self.abs_rel),
            rmse: on_given(self.squared).map(f64::sqrt),
            delta1: on_given(self.within as f64),
        }
    }
}

/// The metrics of a set of pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DepthMetrics {
    /// Pixels with a true depth.
    pub pixels: u64,
    /// Share of them given a depth.
    pub completeness: f64,
    /// Mean |estimate − truth| / truth on the pixels given one.
    pub abs_rel: Option<f64>,
    /// Root mean square error, metres, on the pixels given one.
    pub rmse: Option<f64>,
    /// Share of the pixels given one within a factor 1.25 of the truth.
    pub delta1: Option<f64>,
}

/// Depth scores of a sequence: overall, per surface kind and how long the estimator took.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DepthEvaluation {
    /// Frames scored.
    pub frames: usize,
    /// Frames the estimator gave some depth.
    pub frames_with_depth: usize,
    /// Every pixel with a true depth.
    pub overall: DepthScore,
    /// By label byte ([`SemanticLabel`]), when the frames have labels.
    pub by_label: BTreeMap<u8, DepthScore>,
    /// Seconds in the estimator (wall clock; not deterministic).
    pub seconds: f64,
}

impl DepthEvaluation {
    /// Scores one frame: `estimate` against `truth` (the projection's depth kind, 0 = none),
    /// by `labels` when given.
    pub fn add_frame(&mut self, estimate: &[f32], truth: &[f32], labels: Option<&[u8]>) {
        self.frames += 1;
        self.frames_with_depth += usize::from(estimate.iter().any(|d| *d > 0.0));
        for (i, (&e, &t)) in estimate.iter().zip(truth).enumerate() {
            if !(t > 0.0 && t.is_finite()) {
                continue;
            }
            self.overall.add(e, t);
            if let Some(labels) = labels {
                self.by_label.entry(labels[i]).or_default().add(e, t);
            }
        }
    }

    /// A Markdown table: one row overall, one per surface kind.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "{} frames ({} given a depth), {:.2} s a frame in the estimator\n\n| pixels | share of pixels | completeness | AbsRel | RMSE (m) | δ < 1.25 |\n|---|---:|---:|---:|---:|---:|\n",
            self.frames,
            self.frames_with_depth,
            self.seconds / self.frames.max(1) as f64
        );
        let total = self.overall.pixels.max(1) as f64;
        let opt = |v: Option<f64>, digits: usize| {
            v.map_or("–".to_string(), |v| format!("{v:.digits$}"))
        };
        let mut row = |name: &str, score: &DepthScore| {
            let m = score.metrics();
            s.push_str(&format!(
                "| {name} | {:.1} % | {:.1} % | {} | {} | {} |\n",
                100.0 * m.pixels as f64 / total,
                100.0 * m.completeness,
                opt(m.abs_rel, 4),
                opt(m.rmse, 3),
                opt(m.delta1.map(|v| 100.0 * v), 1)
            ));
        };
        row("**all**", &self.overall);
        for (label, score) in &self.by_label {
            row(&label_name(*label), score);
        }
        s
    }

    /// The scores as JSON values (overall and by label name).
    pub fn to_json(&self) -> serde_json::Value {
        let by_label: BTreeMap<String, DepthMetrics> = self
            .by_label
            .iter()
            .map(|(label, score)| (label_name(*label), score.metrics()))
            .collect();
        serde_json::json!({
            "frames": self.frames,
            "frames_with_depth": self.frames_with_depth,
            "seconds_per_frame": self.seconds / self.frames.max(1) as f64,
            "overall": self.overall.metrics(),
            "by_label": by_label,
        })
    }
}

/// Runs `estimator` over every `stride`-th frame of `sequence` (at most `max_frames`), in
/// order, and scores each frame's depth against the sequence's own; with `depth_out`, each
/// estimate is also written there as `<stem>.png` (16-bit millimetres, 0 = none);
/// `progress(done, total)` after every frame.
pub fn evaluate_depth(
    sequence: &Sequence,
    estimator: &mut dyn DepthEstimator,
    stride: usize,
    max_frames: Option<usize>,
    depth_out: Option<&Path>,
    parallelism: &Parallelism,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<DepthEvaluation, DatasetError> {
    if !sequence.has_depth() {
        return Err(DatasetError::Settings(format!(
            "{}: the sequence has no depth/ to score the estimate against",
            sequence.root.display()
        )));
    }
    let picked: Vec<usize> = (0..sequence.len())
        .step_by(stride.max(1))
        .take(max_frames.unwrap_or(usize::MAX))
        .collect();
    let mut out = DepthEvaluation::default();
    for (done, &i) in picked.iter().enumerate() {
        let frame = sequence.read_frame(i)?;
        let image = PosedImage::of_frame(&frame);
        let key = FrameKey {
            stream: 0,
            image: i as u64,
        };
        let t0 = Instant::now();
        let estimate = estimator
            .estimate(&image, key, parallelism)
            .map_err(|source| DatasetError::Depth {
                path: sequence.frames[i].main_file().to_path_buf(),
                source,
            })?;
        out.seconds += t0.elapsed().as_secs_f64();
        let depth = estimate.as_ref().map_or(&frame.depth, |e| &e.depth);
        out.add_frame(depth, &frame.depth, frame.labels.as_deref());
        if let Some(dir) = depth_out {
            let path = dir.join(format!("{}.png", sequence.frames[i].stem));
            let (w, h) = (frame.projection.width(), frame.projection.height());
            write_depth_png(&path, w, h, depth)
                .map_err(|e| DatasetError::Settings(e.to_string()))?;
        }
        progress(done + 1, picked.len());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_count_completeness_and_errors_per_label() {
        let mut e = DepthEvaluation::default();
        let truth = [2.0, 2.0, 4.0, 0.0];
        let estimate = [2.2, 0.0, 4.0, 3.0];
        let labels = [SemanticLabel::Wall as u8, SemanticLabel::Wall as u8, 1, 1];
        e.add_frame(&estimate, &truth, Some(&labels));
        let all = e.overall.metrics();
        assert_eq!(all.pixels, 3, "a pixel without truth is not scored");
        assert!((all.completeness - 2.0 / 3.0).abs() < 1e-12);
        assert!((all.abs_rel.unwrap() - 0.05).abs() < 1e-6);
        assert!((all.rmse.unwrap() - (0.04f64 / 2.0).sqrt()).abs() < 1e-6);
        assert_eq!(all.delta1, Some(1.0));
        let wall = e.by_label[&(SemanticLabel::Wall as u8)].metrics();
        assert_eq!((wall.pixels, wall.completeness), (2, 0.5));
        let page = e.to_markdown();
        assert!(
            page.contains("| wall | 66.7 % | 50.0 % | 0.1000 |"),
            "{page}"
        );
        assert_eq!(DepthScore::default().metrics().abs_rel, None);
    }
}
