//! Reconstruction metrics as Atlas (Murez et al. 2020, `atlas/evaluation.py`) and NeuralRecon
//! (Sun et al. 2021, `tools/evaluation_utils.py`) compute them: both meshes become point
//! sets (here: points sampled uniformly on the surface, area-weighted and seeded, then
//! averaged on a 2 cm voxel grid as Atlas's `voxel_down_sample`; or the mesh vertices as
//! Atlas reads them), nearest neighbours are found both ways through a k-d tree (kiddo),
//! and with d(p, Q) the distance from p to its nearest point of Q:
//!
//! - accuracy = mean over predicted points p of d(p, GT); completeness = mean over GT
//!   points g of d(g, prediction); Chamfer distance = (accuracy + completeness) / 2;
//! - precision = share of predicted points with d < τ; recall = share of GT points with
//!   d < τ; F-score = 2·P·R / (P + R); τ = 5 cm by default.
//!
//! The ground truth is first culled to what the cameras saw ([`VisibilityCuller`]): a GT
//! point is kept when some frame's depth image, at the pixel the point projects to, measures
//! the point's own depth within a tolerance (so it was in view and not occluded).

use std::fmt::Write as _;

use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use panofleet_engine::resources::Parallelism;
use panofleet_engine::rng::stream;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::frame::{DepthFrame, WorldToCamera};
use super::mesh::ColouredMesh;

/// Errors of evaluation.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EvalError {
    /// The ground truth has no points after sampling and culling.
    #[error("the ground truth has no points (an empty mesh, or nothing of it was visible)")]
    EmptyGroundTruth,
    /// A setting is out of range.
    #[error("{0}")]
    Settings(String),
}

/// How a mesh becomes a point set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Sampling {
    /// Points sampled uniformly on the surface, this many per m² on average.
    Uniform {
        /// Points per square metre.
        density: f64,
    },
    /// The mesh vertices (what Atlas reads with `read_point_cloud`).
    Vertices,
}

/// Evaluation settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalOptions {
    /// Distance threshold τ of precision, recall and F-score, metres (0.05).
    pub threshold: f32,
    /// Mesh → points (uniform, 10 000 per m², i.e. a 1 cm spacing).
    pub sampling: Sampling,
    /// Voxel of the averaging down-sample, metres (Atlas: 0.02); `None` keeps every point.
    pub downsample: Option<f32>,
    /// Seed of the surface sampling.
    pub seed: u64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            threshold: 0.05,
            sampling: Sampling::Uniform { density: 10_000.0 },
            downsample: Some(0.02),
            seed: 0,
        }
    }
}

impl EvalOptions {
    fn validate(&self) -> Result<(), EvalError> {
        if !(self.threshold > 0.0 && self.threshold.is_finite()) {
            return Err(EvalError::Settings(format!(
                "threshold {} m: use a positive distance such as 0.05",
                self.threshold
            )));
        }
        if let Sampling::Uniform { density } = self.sampling
            && !(density > 0.0 && density <= 1e7)
        {
            return Err(EvalError::Settings(format!(
                "sampling density {density} per m²: use 1 to 10⁷, e.g. 10000"
            )));
        }
        if let Some(v) = self.downsample
            && !(v > 0.0 && v.is_finite())
        {
            return Err(EvalError::Settings(format!(
                "down-sample voxel {v} m: use a positive size such as 0.02, or none"
            )));
        }
        Ok(())
    }
}

/// The metrics of one prediction against one ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Mean distance from predicted points to the ground truth, metres (∞ without
    /// prediction; written as null in JSON).
    pub accuracy: f64,
    /// Mean distance from ground-truth points to the prediction, metres.
    pub completeness: f64,
    /// (accuracy + completeness) / 2, metres.
    pub chamfer: f64,
    /// Share of predicted points within τ of the ground truth.
    pub precision: f64,
    /// Share of ground-truth points within τ of the prediction.
    pub recall: f64,
    /// 2·P·R / (P + R) (0 when both are 0).
    pub fscore: f64,
    /// τ, metres.
    pub threshold: f64,
    /// Predicted points evaluated.
    pub predicted_points: usize,
    /// Ground-truth points evaluated (after culling).
    pub ground_truth_points: usize,
    /// Why these numbers mean nothing, when they do not (a prediction with no surface):
    /// such a report is no result, and the command line refuses to print it as one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub invalid: Option<String>,
    /// What a reader of the numbers should know (a sampling density lowered to the cap).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

impl EvalReport {
    /// A Markdown table of the metrics.
    pub fn to_markdown(&self) -> String {
        let cm = |v: f64| {
            if v.is_finite() {
                format!("{:.2} cm", v * 100.0)
            } else {
                "∞".into()
            }
        };
        let mut s = String::new();
        if let Some(why) = &self.invalid {
            let _ = writeln!(s, "**No result: {why}.**\n");
        }
        for note in &self.notes {
            let _ = writeln!(s, "Note: {note}.\n");
        }
        s.push_str("| metric | value |\n|---|---|\n");
        let _ = writeln!(s, "| accuracy (pred → GT, mean) | {} |", cm(self.accuracy));
        let _ = writeln!(
            s,
            "| completeness (GT → pred, mean) | {} |",
            cm(self.completeness)
        );
        let _ = writeln!(s, "| Chamfer distance | {} |", cm(self.chamfer));
        let t = self.threshold * 100.0;
        let _ = writeln!(s, "| precision @ {t:.0} cm | {:.4} |", self.precision);
        let _ = writeln!(s, "| recall @ {t:.0} cm | {:.4} |", self.recall);
        let _ = writeln!(s, "| **F-score @ {t:.0} cm** | **{:.4}** |", self.fscore);
        let _ = writeln!(
            s,
            "| points (pred / GT) | {} / {} |",
            self.predicted_points, self.ground_truth_points
        );
        s
    }
}

/// Points sampled uniformly on `mesh`, `density` per m² on average: per triangle
/// ⌊area · density⌋ points plus one more with the fractional probability, uniform in the
/// triangle, from `rng::stream(seed, "mapping.eval_sampling", triangle index)`.
pub fn sample_surface(mesh: &ColouredMesh, density: f64, seed: u64) -> Vec<Vec3> {
    let mut out = Vec::with_capacity((mesh.area() * density) as usize + 16);
    for (ti, t) in mesh.triangles.iter().enumerate() {
        let [a, b, c] = mesh.corners(t);
        let expected = mesh.triangle_area(t) * density;
        if !(expected > 0.0) {
            continue;
        }
        let mut rng = stream(seed, "mapping.eval_sampling", ti as u64);
        let count = expected.floor() as usize + usize::from(rng.random::<f64>() < expected.fract());
        for _ in 0..count {
            let (mut r1, mut r2) = (rng.random::<f32>(), rng.random::<f32>());
            if r1 + r2 > 1.0 {
                r1 = 1.0 - r1;
                r2 = 1.0 - r2;
            }
            out.push(a + (b - a) * r1 + (c - a) * r2);
        }
    }
    out
}

/// The mean of the points in each `voxel`-sized cell (Open3D's `voxel_down_sample`), cells
/// in sorted order.
pub fn voxel_downsample(points: &[Vec3], voxel: f32) -> Vec<Vec3> {
    let mut keyed: Vec<((i32, i32, i32), Vec3)> = points
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| {
            let k = (*p / voxel).floor().as_ivec3();
            ((k.x, k.y, k.z), *p)
        })
        .collect();
    keyed.sort_by_key(|(k, _)| *k);
    let mut out = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let mut j = i;
        let mut sum = glam::DVec3::ZERO;
        while j < keyed.len() && keyed[j].0 == keyed[i].0 {
            sum += keyed[j].1.as_dvec3();
            j += 1;
        }
        out.push((sum / (j - i) as f64).as_vec3());
        i = j;
    }
    out
}

/// The most points sampled on one mesh: a density that would give more is lowered (and the
/// report says so), so that a mesh of huge area (one 100 m triangle) is evaluated in seconds
/// and a few hundred MB instead of minutes and gigabytes. 2·10⁷ points cover 2000 m² at the
/// default 1 cm spacing, more than any indoor scene's surface here.
pub const MAX_SAMPLED_POINTS: f64 = 2e7;

/// The sampling density used for a mesh of `area` m² when `density` is asked: `density`, or
/// lower so that at most [`MAX_SAMPLED_POINTS`] are drawn.
pub fn capped_density(area: f64, density: f64) -> f64 {
    if area * density > MAX_SAMPLED_POINTS {
        MAX_SAMPLED_POINTS / area
    } else {
        density
    }
}

/// The point set of a mesh under `options` (sampling at the [`capped_density`], then
/// down-sampling).
pub fn mesh_points(mesh: &ColouredMesh, options: &EvalOptions) -> Vec<Vec3> {
    sampled_points(mesh, options, "mesh").0
}

/// [`mesh_points`], with the note a report carries when the density was lowered to the cap
/// (`what` names the mesh in it).
fn sampled_points(
    mesh: &ColouredMesh,
    options: &EvalOptions,
    what: &str,
) -> (Vec<Vec3>, Option<String>) {
    let (raw, note) = match options.sampling {
        Sampling::Uniform { density } => {
            let area = mesh.area();
            let used = capped_density(area, density);
            let note = (used < density).then(|| {
                format!(
                    "the {what}'s {area:.0} m² were sampled at {used:.0} points per m², not {density:.0} (the cap of {MAX_SAMPLED_POINTS:.0} points)"
                )
            });
            (sample_surface(mesh, used, options.seed), note)
        }
        Sampling::Vertices => (mesh.positions.clone(), None),
    };
    let points = match options.downsample {
        Some(v) => voxel_downsample(&raw, v),
        None => raw,
    };
    (points, note)
}

/// A k-d tree over a point set.
pub struct NearestNeighbours {
    tree: Option<ImmutableKdTree<f32, 3>>,
}

impl NearestNeighbours {
    /// Builds the tree.
    pub fn new(points: &[Vec3]) -> Self {
        let coords: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
        let tree = if coords.is_empty() {
            None
        } else {
            ImmutableKdTree::new_from_slice(&coords).ok()
        };
        Self { tree }
    }

    /// Distance (metres) from `p` to the nearest point (∞ for an empty set).
    #[inline]
    pub fn distance(&self, p: Vec3) -> f32 {
        match &self.tree {
            Some(t) => t
                .query(&p.to_array())
                .nearest_one::<SquaredEuclidean<f32>>()
                .execute()
                .distance
                .sqrt(),
            None => f32::INFINITY,
        }
    }

    /// Whether some point of the set lies closer than `radius` to `p`: a search pruned at the
    /// radius, far cheaper than [`Self::distance`] for a query far from every point.
    #[inline]
    pub fn has_within(&self, p: Vec3, radius: f32) -> bool {
        match &self.tree {
            Some(t) => !t
                .query(&p.to_array())
                .nearest_n::<SquaredEuclidean<f32>>(std::num::NonZeroUsize::MIN)
                .within(radius * radius)
                .exclusive_boundaries()
                .execute()
                .is_empty(),
            None => false,
        }
    }

    /// The share of `queries` with a point of the set closer than `radius` (0 for no
    /// queries), computed in parallel: precision or recall alone, without the distances.
    pub fn share_within(&self, queries: &[Vec3], radius: f32, parallelism: &Parallelism) -> f64 {
        if queries.is_empty() {
            return 0.0;
        }
        const CHUNK: usize = 4096;
        let mut hit = vec![false; queries.len()];
        parallelism.for_each_chunk_mut(&mut hit, CHUNK, |ci, chunk| {
            for (k, h) in chunk.iter_mut().enumerate() {
                *h = self.has_within(queries[ci * CHUNK + k], radius);
            }
        });
        hit.iter().filter(|h| **h).count() as f64 / queries.len() as f64
    }

    /// Distances from every query point, computed in parallel (order kept).
    pub fn distances(&self, queries: &[Vec3], parallelism: &Parallelism) -> Vec<f32> {
        const CHUNK: usize = 4096;
        let mut out = vec![0.0f32; queries.len()];
        parallelism.for_each_chunk_mut(&mut out, CHUNK, |ci, chunk| {
            for (k, d) in chunk.iter_mut().enumerate() {
                *d = self.distance(queries[ci * CHUNK + k]);
            }
        });
        out
    }
}

/// One direction of [`evaluate_points`]: the mean distance from `points` to the set `target`
/// was built over (∞ for no points) and the share of `points` within `threshold` of it (0 for
/// no points). From the prediction to the truth this is accuracy and precision; from the
/// truth to the prediction, completeness and recall. A caller that needs one of the two pays
/// for one set of queries (the other direction's can be most of an evaluation's time).
pub fn one_way(
    points: &[Vec3],
    target: &NearestNeighbours,
    threshold: f32,
    parallelism: &Parallelism,
) -> (f64, f64) {
    if points.is_empty() {
        return (f64::INFINITY, 0.0);
    }
    let d = target.distances(points, parallelism);
    let mean = d.iter().map(|v| *v as f64).sum::<f64>() / d.len() as f64;
    let share = d.iter().filter(|v| **v < threshold).count() as f64 / d.len() as f64;
    (mean, share)
}

/// Metrics between two point sets.
pub fn evaluate_points(
    predicted: &[Vec3],
    ground_truth: &[Vec3],
    threshold: f32,
    parallelism: &Parallelism,
) -> Result<EvalReport, EvalError> {
    if ground_truth.is_empty() {
        return Err(EvalError::EmptyGroundTruth);
    }
    let (accuracy, precision) = one_way(
        predicted,
        &NearestNeighbours::new(ground_truth),
        threshold,
        parallelism,
    );
    let (completeness, recall) = one_way(
        ground_truth,
        &NearestNeighbours::new(predicted),
        threshold,
        parallelism,
    );
    let fscore = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    Ok(EvalReport {
        accuracy,
        completeness,
        chamfer: (accuracy + completeness) / 2.0,
        precision,
        recall,
        fscore,
        threshold: threshold as f64,
        predicted_points: predicted.len(),
        ground_truth_points: ground_truth.len(),
        invalid: predicted.is_empty().then(|| {
            "the prediction has no surface points (an empty mesh, or only degenerate faces)"
                .to_string()
        }),
        notes: Vec::new(),
    })
}

/// Metrics of a predicted mesh against a ground-truth mesh, the ground truth optionally
/// culled by `visible` (a filter built over the ground truth's point set, see
/// [`VisibilityCuller::for_mesh`]).
pub fn evaluate_meshes(
    predicted: &ColouredMesh,
    ground_truth: &ColouredMesh,
    visible: Option<&VisibilityCuller>,
    options: &EvalOptions,
    parallelism: &Parallelism,
) -> Result<EvalReport, EvalError> {
    options.validate()?;
    let (pred, pred_note) = sampled_points(predicted, options, "prediction");
    let (gt, gt_note) = match visible {
        Some(v) => (v.visible_points(), None),
        None => sampled_points(ground_truth, options, "ground truth"),
    };
    let mut report = evaluate_points(&pred, &gt, options.threshold, parallelism)?;
    report.notes.extend(pred_note.into_iter().chain(gt_note));
    Ok(report)
}

/// Marks the points of a ground-truth point set that some frame saw (see the module
/// documentation).
#[derive(Clone, Debug)]
pub struct VisibilityCuller {
    points: Vec<Vec3>,
    seen: Vec<bool>,
    /// Depth agreement needed, metres: `absolute + relative · depth`.
    pub absolute_tolerance: f32,
    /// Depth agreement needed per metre of depth.
    pub relative_tolerance: f32,
    /// Farthest depth that counts, metres.
    pub max_depth: f32,
}

impl VisibilityCuller {
    /// A culler over `points` (none seen yet), tolerance 3 cm + 1 % of the depth.
    pub fn new(points: Vec<Vec3>) -> Self {
        let n = points.len();
        Self {
            points,
            seen: vec![false; n],
            absolute_tolerance: 0.03,
            relative_tolerance: 0.01,
            max_depth: f32::INFINITY,
        }
    }

    /// A culler over the point set of `mesh` under `options`.
    pub fn for_mesh(mesh: &ColouredMesh, options: &EvalOptions) -> Self {
        Self::new(mesh_points(mesh, options))
    }

    /// Marks the points `frame` sees.
    pub fn observe(&mut self, frame: &DepthFrame, parallelism: &Parallelism) {
        if frame.validate().is_err() {
            return;
        }
        const CHUNK: usize = 8192;
        let tf = WorldToCamera::of_pose(&frame.pose);
        let w = frame.projection.width() as usize;
        let points = &self.points;
        let (abs, rel, max_depth) = (
            self.absolute_tolerance,
            self.relative_tolerance,
            self.max_depth,
        );
        parallelism.for_each_chunk_mut(&mut self.seen, CHUNK, |ci, chunk| {
            for (k, s) in chunk.iter_mut().enumerate() {
                if *s {
                    continue;
                }
                let p = tf.apply(points[ci * CHUNK + k]);
                let Some((c, r, depth)) = frame.projection.project(p) else {
                    continue;
                };
                let Some((c, r)) = frame.projection.nearest_pixel(c, r) else {
                    continue;
                };
                if let Some(d) = frame.depth_at(r * w + c)
                    && d <= max_depth
                    && (d - depth).abs() <= abs + rel * depth
                {
                    *s = true;
                }
            }
        });
    }

    /// The points seen so far.
    pub fn visible_points(&self) -> Vec<Vec3> {
        self.points
            .iter()
            .zip(&self.seen)
            .filter(|(_, s)| **s)
            .map(|(p, _)| *p)
            .collect()
    }

    /// Share of the points seen so far.
    pub fn visible_fraction(&self) -> f64 {
        if self.points.is_empty() {
            return 0.0;
        }
        self.seen.iter().filter(|s| **s).count() as f64 / self.points.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A w × h plane at height z made of 0.25 m squares.
    fn plane(w: f32, h: f32, z: f32) -> ColouredMesh {
        let mut m = ColouredMesh::default();
        let (nx, ny) = ((w / 0.25) as u32, (h / 0.25) as u32);
        for j in 0..=ny {
            for i in 0..=nx {
                m.positions
                    .push(Vec3::new(i as f32 * 0.25, j as f32 * 0.25, z));
                m.colours.push([0, 0, 0]);
            }
        }
        for j in 0..ny {
            for i in 0..nx {
                let v = j * (nx + 1) + i;
                m.triangles.push([v, v + 1, v + nx + 2]);
                m.triangles.push([v, v + nx + 2, v + nx + 1]);
            }
        }
        m
    }

    #[test]
    fn planes_three_cm_apart_have_accuracy_three_cm_and_f_one() {
        let par = Parallelism::serial();
        let r = evaluate_meshes(
            &plane(1.0, 1.0, 0.03),
            &plane(1.0, 1.0, 0.0),
            None,
            &EvalOptions::default(),
            &par,
        )
        .unwrap();
        assert!((r.accuracy - 0.03).abs() < 0.002, "{r:?}");
        assert!((r.completeness - 0.03).abs() < 0.002, "{r:?}");
        assert!((r.chamfer - 0.03).abs() < 0.002);
        assert_eq!((r.precision, r.recall, r.fscore), (1.0, 1.0, 1.0));
        let far = evaluate_meshes(
            &plane(1.0, 1.0, 0.08),
            &plane(1.0, 1.0, 0.0),
            None,
            &EvalOptions::default(),
            &par,
        )
        .unwrap();
        assert_eq!(far.fscore, 0.0);
        assert!((far.accuracy - 0.08).abs() < 0.002);
        assert!(r.to_markdown().contains("**1.0000**"));
    }

    #[test]
    fn half_a_plane_has_full_precision_and_half_recall() {
        let par = Parallelism::serial();
        let r = evaluate_meshes(
            &plane(0.5, 1.0, 0.0),
            &plane(1.0, 1.0, 0.0),
            None,
            &EvalOptions::default(),
            &par,
        )
        .unwrap();
        assert!(r.precision > 0.999, "{r:?}");
        assert!((r.recall - 0.5).abs() < 0.06, "{r:?}");
        let f = 2.0 * r.precision * r.recall / (r.precision + r.recall);
        assert!((r.fscore - f).abs() < 1e-12);
        // Completeness: half the GT is 0–0.5 m away (mean 0.25 m), the other half ~0.
        assert!((r.completeness - 0.125).abs() < 0.02, "{r:?}");
        let json = serde_json::to_string(&r).unwrap();
        assert!(json.contains("\"fscore\""));
    }

    #[test]
    fn the_pruned_share_equals_the_share_of_exact_distances() {
        // A plane's points against queries near it, on it, exactly at the radius and far
        // away (the far ones are what the pruning saves).
        let set = sample_surface(&plane(1.0, 1.0, 0.0), 4000.0, 1);
        let tree = NearestNeighbours::new(&set);
        let mut queries = sample_surface(&plane(1.5, 1.5, 0.03), 2000.0, 2);
        queries.extend(sample_surface(&plane(1.0, 1.0, 9.0), 500.0, 3));
        queries.push(set[0] + Vec3::new(0.0, 0.0, 0.05));
        let par = Parallelism::with_threads(2);
        let exact = tree.distances(&queries, &par);
        for r in [0.01, 0.05, 0.2] {
            let want = exact.iter().filter(|d| **d < r).count() as f64 / queries.len() as f64;
            assert_eq!(tree.share_within(&queries, r, &par), want, "radius {r}");
            assert_eq!(one_way(&queries, &tree, r, &par).1, want);
        }
        // Strictly closer: a point exactly at the radius is not within it.
        assert!(!NearestNeighbours::new(&[Vec3::ZERO]).has_within(Vec3::new(0.0, 0.0, 0.5), 0.5));
        assert!(NearestNeighbours::new(&[Vec3::ZERO]).has_within(Vec3::new(0.0, 0.0, 0.49), 0.5));
        assert_eq!(
            NearestNeighbours::new(&[]).share_within(&queries, 1.0, &par),
            0.0
        );
        assert_eq!(tree.share_within(&[], 1.0, &par), 0.0);
    }

    #[test]
    fn sampling_is_uniform_and_seeded_and_downsampling_averages() {
        let m = plane(1.0, 2.0, 0.5);
        let a = sample_surface(&m, 5000.0, 3);
        assert!(((a.len() as f64) - 10_000.0).abs() < 4.0 * 100.0);
        assert_eq!(a, sample_surface(&m, 5000.0, 3));
        assert_ne!(a, sample_surface(&m, 5000.0, 4));
        let left = a.iter().filter(|p| p.y < 1.0).count() as f64 / a.len() as f64;
        assert!((left - 0.5).abs() < 0.03);
        let d = voxel_downsample(&a, 0.02);
        // 2 points per 2 cm cell on average: 5000 · (1 − e⁻²) ≈ 4323 cells are occupied.
        assert!(d.len() > 4200 && d.len() < 4450, "{}", d.len());
        assert!(d.iter().all(|p| (p.z - 0.5).abs() < 1e-6));
        let empty = evaluate_points(&[], &a, 0.05, &Parallelism::serial()).unwrap();
        assert_eq!((empty.fscore, empty.accuracy), (0.0, f64::INFINITY));
        assert!(empty.invalid.is_some() && empty.to_markdown().contains("No result"));
        // A huge surface is sampled at a lowered density, and the report says so.
        assert_eq!(capped_density(10.0, 1e4), 1e4);
        assert_eq!(capped_density(1e5, 1e4), MAX_SAMPLED_POINTS / 1e5);
        assert_eq!(
            evaluate_points(&a, &[], 0.05, &Parallelism::serial()),
            Err(EvalError::EmptyGroundTruth)
        );
    }
}
