//! Depth from colour: multi-view stereo by sweeping depth hypotheses through a reference
//! frame's rays — on the sphere for an equirectangular frame (sphere sweeping, Meuleman et
//! al., CVPR 2021, "Real-time sphere sweeping stereo from multiview fisheye images"), and
//! through fronto-parallel planes for a pinhole frame (plane sweeping, Collins 1996; Häne et
//! al. 2014 on fisheye images). One method for every camera: the hypothesis is the
//! projection's own depth kind (the range along the ray for an ERP, the z-depth for a pinhole),
//! so the point of pixel `p` at hypothesis `t` is `centre + ray(p)·t` with the projection's ray.
//!
//! Per frame:
//! 1. **Partners**: earlier frames of the same stream whose baseline lies in
//!    `[min_baseline, max_baseline]` (and, for pinholes, whose optical axis is within
//!    `max_axis_angle_deg`), the one nearest the `baseline` target first, then others at least
//!    `min_baseline` from those chosen, up to `neighbours`.
//! 2. **Matching cost**: `hypotheses` depths spaced evenly in inverse depth; at each, every
//!    partner is sampled where the point would appear in it, and the reference and the warped
//!    partner are compared by zero-mean normalised cross-correlation (ZNCC) over a window
//!    (columns wrap round an ERP, rows stop at its poles). The cost is 1 − ZNCC averaged over
//!    the partners that see the point; a window without texture in the reference costs 1 at
//!    every depth (it says nothing).
//! 3. **Aggregation**: semi-global matching (Hirschmüller 2008) along the four image axes —
//!    a change of one hypothesis between neighbours costs `smoothness_small`, a larger jump
//!    `smoothness_large` — which carries depth from edges and corners across walls with no
//!    texture of their own.
//! 4. **Winner and filters**: the least aggregated cost, refined between its neighbouring
//!    hypotheses by a parabola; kept when it lies inside the swept interval, is unique (the
//!    best cost at most `1 − uniqueness` of the best cost more than one hypothesis away) and is
//!    consistent with the partners' own depths: reprojected into each partner that has a
//!    depth there, it must agree within `consistency_tolerance` (relative) in at least
//!    `consistent_partners` of them, and is triangulated from a wide enough angle (the
//!    parallax to some partner at least `min_parallax_deg`: near the direction of travel no
//!    baseline tells depths apart). The confidence handed to fusion grows with how many
//!    partners agree and how closely: each agreeing partner adds (1 − e/tolerance)², e its
//!    relative difference, and the sum is divided by the number of partners.
//!
//! Only colour and poses are read: never the renderer's depth. [`StereoDepth`] is a
//! [`DepthEstimator`] that keeps the last frames of each stream (grey levels, pose and the
//! depth it estimated), so it runs causally, frame by frame, as the fusion front door hands it
//! images; a stream's first frame has no partner and gets no depth. Every step is a pure
//! function of the frames, computed in a fixed order per row or column: the depth is the same
//! for any thread count.

use std::collections::{BTreeMap, VecDeque};

use glam::Vec3;
use panofleet_engine::resources::Parallelism;
use panofleet_render::PinholeIntrinsics;
use serde::{Deserialize, Serialize};
use wide::f32x8;

use crate::depth::{DepthError, DepthEstimator, EstimatedDepth};
use crate::frame::{FrameKey, PosedImage, Projection, WorldToCamera};
use crate::integrate::{fast_atan2, fast_atan2_x8};

/// How many earlier frames of a stream are kept as candidate partners: for an ERP, the last
/// 32 kept (a frame is kept only when it lies at least half the shortest baseline from the last
/// one kept, or looks another way); for a pinhole, the last 32 looking about its way (within
/// 25°), each kept only when it lies half the shortest baseline from the last one kept that
/// looks that way — so the four views of a 360° camera in one stream, or a phone sweeping to
/// and fro, keep partners spread over a metre and more for every direction they look.
const HISTORY: usize = 32;

/// At most this many frames of a pinhole stream are kept in all (the oldest go first).
const PINHOLE_HISTORY: usize = 4 * HISTORY;

/// Frames whose optical axes' cosine is at least this look about the same way (25°).
const SAME_WAY: f32 = 0.9;

/// Settings of the stereo depth source. Written in a scene's `mapping` entry as
/// `depth: Stereo()` (the defaults) or `depth: Stereo(downsample: 4, hypotheses: 96)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StereoSettings {
    /// Depth hypotheses, evenly spaced in inverse depth.
    pub hypotheses: u32,
    /// The nearest depth swept, metres.
    pub min_depth: f32,
    /// The farthest depth swept, metres.
    pub max_depth: f32,
    /// Half side of the matching window, pixels of the swept image (3: 7 × 7).
    pub window: u32,
    /// Partner frames matched against each reference.
    pub neighbours: u32,
    /// The baseline the first partner is chosen nearest to, metres.
    pub baseline: f32,
    /// Shortest baseline of a partner, metres (shorter pairs cannot tell depths apart).
    pub min_baseline: f32,
    /// Longest baseline of a partner, metres (longer pairs see too different views).
    pub max_baseline: f32,
    /// Largest angle between a pinhole partner's optical axis and the reference's, degrees.
    pub max_axis_angle_deg: f32,
    /// Semi-global matching: the cost of a one-hypothesis step between neighbours.
    pub smoothness_small: f32,
    /// Semi-global matching: the cost of a larger jump between neighbours.
    pub smoothness_large: f32,
    /// Least margin of the best aggregated cost below the best one more than a hypothesis
    /// away (0 keeps every winner).
    pub uniqueness: f32,
    /// Least standard deviation of a reference window's grey level (0–1) for its matching
    /// cost to count.
    pub min_texture: f32,
    /// Partners whose own depth must agree for a pixel to keep its depth (0: no check).
    pub consistent_partners: u32,
    /// Relative depth difference within which a partner agrees.
    pub consistency_tolerance: f32,
    /// Least angle between the rays from the reference and from a partner to the point,
    /// degrees, for its depth to be kept (COLMAP's minimum triangulation angle).
    pub min_parallax_deg: f32,
    /// The frames are swept at 1/`downsample` of their resolution (box-averaged).
    pub downsample: u32,
    /// Depths tried when refining the sweep at twice its resolution (1/(`downsample`/2)),
    /// within one sweep step either way; 0: no refinement (nor with `downsample` 1).
    pub refine_hypotheses: u32,
}

impl Default for StereoSettings {
    fn default() -> Self {
        Self {
            hypotheses: 64,
            min_depth: 0.4,
            max_depth: 12.0,
            window: 3,
            neighbours: 4,
            baseline: 0.4,
            min_baseline: 0.08,
            max_baseline: 1.2,
            max_axis_angle_deg: 30.0,
            smoothness_small: 0.1,
            smoothness_large: 1.5,
            uniqueness: 0.05,
            min_texture: 0.004,
            consistent_partners: 2,
            consistency_tolerance: 0.05,
            min_parallax_deg: 1.0,
            downsample: 4,
            refine_hypotheses: 7,
        }
    }
}

impl StereoSettings {
    /// Checks the settings; the error names the field and its range.
    pub fn validate(&self) -> Result<(), String> {
        let s = self;
        let unit = |v: f32| (0.0..=1.0).contains(&v);
        let checks: [(&str, bool, &str); 18] = [
            (
                "hypotheses",
                (3..=1024).contains(&s.hypotheses),
                "3 to 1024",
            ),
            (
                "min_depth",
                s.min_depth > 0.0 && s.min_depth < s.max_depth,
                "positive and below max_depth",
            ),
            (
                "max_depth",
                s.max_depth.is_finite() && s.max_depth <= 1000.0,
                "at most 1000 m",
            ),
            ("window", (1..=16).contains(&s.window), "1 to 16"),
            ("neighbours", (1..=8).contains(&s.neighbours), "1 to 8"),
            (
                "min_baseline",
                s.min_baseline > 0.0 && s.min_baseline < s.max_baseline,
                "positive and below max_baseline",
            ),
            (
                "max_baseline",
                s.max_baseline.is_finite() && s.max_baseline <= 100.0,
                "at most 100 m",
            ),
            (
                "baseline",
                s.baseline >= s.min_baseline && s.baseline <= s.max_baseline,
                "between min_baseline and max_baseline",
            ),
            (
                "max_axis_angle_deg",
                s.max_axis_angle_deg > 0.0 && s.max_axis_angle_deg <= 180.0,
                "above 0 and at most 180",
            ),
            (
                "smoothness_small",
                s.smoothness_small >= 0.0 && s.smoothness_small <= s.smoothness_large,
                "at least 0 and at most smoothness_large",
            ),
            (
                "smoothness_large",
                s.smoothness_large.is_finite() && s.smoothness_large <= 100.0,
                "at most 100",
            ),
            ("uniqueness", unit(s.uniqueness), "0 to 1"),
            ("min_texture", unit(s.min_texture), "0 to 1"),
            (
                "consistent_partners",
                s.consistent_partners <= s.neighbours,
                "at most neighbours",
            ),
            (
                "consistency_tolerance",
                s.consistency_tolerance > 0.0 && s.consistency_tolerance <= 1.0,
                "above 0 and at most 1",
            ),
            (
                "min_parallax_deg",
                (0.0..=45.0).contains(&s.min_parallax_deg),
                "0 to 45",
            ),
            ("downsample", (1..=16).contains(&s.downsample), "1 to 16"),
            (
                "refine_hypotheses",
                s.refine_hypotheses == 0
                    || (s.refine_hypotheses % 2 == 1 && (3..=63).contains(&s.refine_hypotheses)),
                "0 (no refinement) or odd, 3 to 63",
            ),
        ];
        for (field, ok, range) in checks {
            if !ok {
                return Err(format!("stereo `{field}` must be {range}"));
            }
        }
        Ok(())
    }
}

/// The projection of a frame swept at 1/`s` of its resolution.
fn swept_projection(projection: &Projection, s: usize) -> Projection {
    match projection {
        Projection::Equirectangular { width, height } => Projection::Equirectangular {
            width: width / s as u32,
            height: height / s as u32,
        },
        Projection::Pinhole(k) => {
            let f = s as f64;
            Projection::Pinhole(PinholeIntrinsics {
                fx: k.fx / f,
                fy: k.fy / f,
                cx: (k.cx + 0.5) / f - 0.5,
                cy: (k.cy + 0.5) / f - 0.5,
                width: k.width / s as u32,
                height: k.height / s as u32,
            })
        }
    }
}

/// Where camera-frame point `q` appears in `projection` (column, row), `None` behind a
/// pinhole: [`Projection::project`] with the polynomial arctangent of the integrator (to
/// 1e-5 rad, far below a swept pixel), plain arithmetic the same on every thread.
#[inline]
fn project(projection: &Projection, q: Vec3) -> Option<(f32, f32)> {
    match projection {
        Projection::Equirectangular { width, height } => {
            let horizontal = (q.x * q.x + q.z * q.z).sqrt();
            // NaN fails the comparison too.
            if !(horizontal * horizontal + q.y * q.y > 0.0) {
                return None;
            }
            let lon = fast_atan2(q.x, q.z);
            let lat = fast_atan2(-q.y, horizontal);
            Some((
                (lon * std::f32::consts::FRAC_1_PI * 0.5 + 0.5) * *width as f32 - 0.5,
                (-lat * std::f32::consts::FRAC_1_PI + 0.5) * *height as f32 - 0.5,
            ))
        }
        pinhole => pinhole.project(q).map(|(c, r, _)| (c, r)),
    }
}

/// [`project`] of eight camera-frame points at once (their x, y and z lanes), bit for bit the
/// scalar result in every lane: the same operations in the same order. A lane whose point has
/// no projection (behind a pinhole, at the centre of an ERP, NaN) is false in the mask.
#[inline]
fn project_x8(
    projection: &Projection,
    x: f32x8,
    y: f32x8,
    z: f32x8,
) -> ([f32; 8], [f32; 8], [bool; 8]) {
    let (cols, rows, ok) = match projection {
        Projection::Equirectangular { width, height } => {
            let horizontal = (x * x + z * z).sqrt();
            let ok = (horizontal * horizontal + y * y).simd_gt(f32x8::ZERO);
            let lon = fast_atan2_x8(x, z);
            let lat = fast_atan2_x8(-y, horizontal);
            let pi = f32x8::splat(std::f32::consts::FRAC_1_PI);
            let (half, w, h) = (
                f32x8::splat(0.5),
                f32x8::splat(*width as f32),
                f32x8::splat(*height as f32),
            );
            (
                (lon * pi * half + half) * w - half,
                (-lat * pi + half) * h - half,
                ok,
            )
        }
        Projection::Pinhole(k) => {
            let ok = z.simd_gt(f32x8::ZERO);
            let inv = f32x8::ONE / z;
            (
                f32x8::splat(k.fx as f32) * x * inv + f32x8::splat(k.cx as f32),
                f32x8::splat(k.fy as f32) * y * inv + f32x8::splat(k.cy as f32),
                ok,
            )
        }
    };
    let mask = ok.to_bitmask();
    (
        cols.to_array(),
        rows.to_array(),
        std::array::from_fn(|k| mask & (1 << k) != 0),
    )
}

/// ⌊x⌋ for the sampler's coordinates (`f32::floor` is a libm call without SSE 4.1).
#[inline]
fn floor(x: f32) -> f32 {
    let i = x as i32 as f32;
    if i > x { i - 1.0 } else { i }
}

/// A frame as the sweep keeps it: grey levels at the swept resolution, its pose, and the depth
/// estimated for it (before the consistency check; empty until estimated).
#[derive(Clone, Debug)]
struct SweptFrame {
    projection: Projection,
    width: usize,
    height: usize,
    grey: Vec<f32>,
    centre: Vec3,
    axis: Vec3,
    to_camera: WorldToCamera,
    depth: Vec<f32>,
    /// The same frame at the refinement's resolution, when the sweep is refined.
    finer: Option<Box<SweptFrame>>,
}

impl SweptFrame {
    fn of(image: &PosedImage<'_>, colour: &[u8], s: usize) -> Self {
        let width = image.projection.width() as usize;
        let projection = swept_projection(&image.projection, s);
        let (gw, gh) = (projection.width() as usize, projection.height() as usize);
        let mut grey = vec![0.0f32; gw * gh];
        let norm = 1.0 / (255.0 * (s * s) as f32);
        for (r, row) in grey.chunks_mut(gw).enumerate() {
            for (c, g) in row.iter_mut().enumerate() {
                let mut sum = 0.0f32;
                for dy in 0..s {
                    for dx in 0..s {
                        let i = ((r * s + dy) * width + c * s + dx) * 3;
                        sum += 0.299 * colour[i] as f32
                            + 0.587 * colour[i + 1] as f32
                            + 0.114 * colour[i + 2] as f32;
                    }
                }
                *g = sum * norm;
            }
        }
        let to_camera = WorldToCamera::of_pose(&image.pose);
        Self {
            projection,
            width: gw,
            height: gh,
            grey,
            centre: to_camera.centre,
            axis: to_camera.camera_to_world * Vec3::Z,
            to_camera,
            depth: Vec::new(),
            finer: None,
        }
    }

    fn wraps(&self) -> bool {
        matches!(self.projection, Projection::Equirectangular { .. })
    }

    /// Bilinear grey level at continuous pixel coordinates (ERP columns wrap, rows clamp);
    /// `None` outside a pinhole image.
    #[inline]
    fn sample(&self, col: f32, row: f32) -> Option<f32> {
        let (w, h) = (self.width as i64, self.height as i64);
        // NaN coordinates fail every comparison, so they land outside.
        if !(self.wraps()
            || (col >= 0.0 && row >= 0.0 && col <= (w - 1) as f32 && row <= (h - 1) as f32))
        {
            return None;
        }
        let (c0, r0) = (floor(col), floor(row));
        let (fc, fr) = (col - c0, row - r0);
        let (c0, r0) = (c0 as i64, r0 as i64);
        // The two columns and rows of the taps, wrapped or clamped once (no division unless
        // a column lies more than a turn away, which a projection never gives).
        let (left, right) = if self.wraps() {
            let wrap = |c: i64| {
                if (0..w).contains(&c) {
                    c
                } else if (-w..0).contains(&c) {
                    c + w
                } else if (w..2 * w).contains(&c) {
                    c - w
                } else {
                    c.rem_euclid(w)
                }
            };
            (wrap(c0), wrap(c0 + 1))
        } else {
            (c0.clamp(0, w - 1), (c0 + 1).clamp(0, w - 1))
        };
        let (top_row, bottom_row) = (r0.clamp(0, h - 1) * w, (r0 + 1).clamp(0, h - 1) * w);
        let g = &self.grey;
        let at = |r: i64, c: i64| g[(r + c) as usize];
        let top = at(top_row, left) * (1.0 - fc) + at(top_row, right) * fc;
        let bottom = at(bottom_row, left) * (1.0 - fc) + at(bottom_row, right) * fc;
        Some(top * (1.0 - fr) + bottom * fr)
    }

    /// The depth this frame holds at the nearest pixel to (col, row), if any.
    fn depth_near(&self, col: f32, row: f32) -> Option<f32> {
        let (c, r) = self.projection.nearest_pixel(col, row)?;
        let d = *self.depth.get(r * self.width + c)?;
        (d > 0.0).then_some(d)
    }
}

/// Window means over an image: ERP columns wrap round, other edges cut the window (the
/// count differs there). Keeps its scratch row sums, so the sweep's inner loop allocates
/// nothing.
struct BoxMean {
    width: usize,
    height: usize,
    half: usize,
    wrap: bool,
    across: Vec<f32>,
}

impl BoxMean {
    fn new(width: usize, height: usize, half: usize, wrap: bool) -> Self {
        Self {
            width,
            height,
            half,
            wrap,
            across: vec![0.0; width * height],
        }
    }

    /// The window mean of `src` into `out`.
    fn apply(&mut self, src: &[f32], out: &mut [f32], par: &Parallelism) {
        let (width, height, half, wrap) = (self.width, self.height, self.half, self.wrap);
        par.for_each_chunk_mut(&mut self.across, width, |r, row| {
            let line = &src[r * width..(r + 1) * width];
            for (c, o) in row.iter_mut().enumerate() {
                let mut sum = 0.0;
                if wrap {
                    for d in 0..=2 * half {
                        sum += line[(c + width * (half + 1) + d - half) % width];
                    }
                } else {
                    let (lo, hi) = (c.saturating_sub(half), (c + half).min(width - 1));
                    for v in &line[lo..=hi] {
                        sum += v;
                    }
                }
                *o = sum;
            }
        });
        let across = &self.across;
        par.for_each_chunk_mut(out, width, |r, row| {
            let lo = r.saturating_sub(half);
            let hi = (r + half).min(height - 1);
            let rows = (hi - lo + 1) as f32;
            for (c, o) in row.iter_mut().enumerate() {
                let cols = if wrap {
                    (2 * half + 1) as f32
                } else {
                    ((c + half).min(width - 1) - c.saturating_sub(half) + 1) as f32
                };
                let mut sum = 0.0;
                for rr in lo..=hi {
                    sum += across[rr * width + c];
                }
                *o = sum / (rows * cols);
            }
        });
    }
}

/// One step of a semi-global matching path: the path cost `out` at a pixel from its matching
/// cost `cost` and the path cost `prev` (least value `prev_min`) of the pixel before it;
/// returns the least value of `out`.
#[inline]
fn path_step(
    cost: &[f32],
    prev: &[f32],
    prev_min: f32,
    small: f32,
    large: f32,
    out: &mut [f32],
) -> f32 {
    let d = cost.len();
    let jump = prev_min + large;
    let mut least = f32::INFINITY;
    for k in 0..d {
        let mut m = prev[k];
        if k > 0 {
            m = m.min(prev[k - 1] + small);
        }
        if k + 1 < d {
            m = m.min(prev[k + 1] + small);
        }
        let v = cost[k] + m.min(jump) - prev_min;
        out[k] = v;
        least = least.min(v);
    }
    least
}

/// Both semi-global paths along one line of `len` pixels (forwards, then backwards), each
/// pixel's path costs added to `out[i·d..(i + 1)·d]`; `cost(i)` is pixel `i`'s matching cost.
fn aggregate_line<'c>(
    len: usize,
    d: usize,
    small: f32,
    large: f32,
    cost: impl Fn(usize) -> &'c [f32],
    out: &mut [f32],
) {
    let mut prev = vec![0.0f32; d];
    let mut next = vec![0.0f32; d];
    for pass in 0..2 {
        let mut prev_min = 0.0;
        for step in 0..len {
            let i = if pass == 0 { step } else { len - 1 - step };
            let here = cost(i);
            prev_min = if step == 0 {
                next.copy_from_slice(here);
                here.iter().copied().fold(f32::INFINITY, f32::min)
            } else {
                path_step(here, &prev, prev_min, small, large, &mut next)
            };
            for (t, v) in out[i * d..(i + 1) * d].iter_mut().zip(&next) {
                *t += v;
            }
            std::mem::swap(&mut prev, &mut next);
        }
    }
}

/// Semi-global aggregation of the cost volume `cost` (pixel-major, `d` hypotheses a pixel)
/// along rows (both ways) and columns (both ways): the sum of the four path costs.
fn aggregate(
    cost: &[f32],
    w: usize,
    h: usize,
    d: usize,
    small: f32,
    large: f32,
    par: &Parallelism,
) -> Vec<f32> {
    let mut total = vec![0.0f32; w * h * d];
    // Along rows: each row is one task, its two paths summed in a fixed order.
    par.for_each_chunk_mut(&mut total, w * d, |r, row| {
        let costs = &cost[r * w * d..(r + 1) * w * d];
        aggregate_line(w, d, small, large, |c| &costs[c * d..(c + 1) * d], row);
    });
    // Along columns: each column is one task writing its own column-major buffer, then
    // added to the total row by row.
    let mut columns = vec![0.0f32; w * h * d];
    par.for_each_chunk_mut(&mut columns, h * d, |c, column| {
        aggregate_line(
            h,
            d,
            small,
            large,
            |r| &cost[(r * w + c) * d..(r * w + c + 1) * d],
            column,
        );
    });
    par.for_each_chunk_mut(&mut total, w * d, |r, row| {
        for c in 0..w {
            let src = &columns[(c * h + r) * d..(c * h + r + 1) * d];
            for (t, v) in row[c * d..(c + 1) * d].iter_mut().zip(src) {
                *t += v;
            }
        }
    });
    total
}

/// Keeps a depth only where the point is triangulated from a wide enough angle (the
/// largest parallax between the reference's and a partner's ray to it is at least
/// `min_parallax_deg`: near the direction of travel no baseline tells depths apart) and at
/// least `consistent_partners` partners, reprojected, agree with it within
/// `consistency_tolerance` (relative); returns each pixel's confidence: the mean over the
/// partners of (1 − e/tolerance)² for those that agree (e their relative difference), 0 where
/// the depth was dropped, 1 for every kept depth when no agreement is required.
/// Partners without a depth at the point neither agree nor disagree.
fn consistency(
    reference: &SweptFrame,
    depth: &mut [f32],
    partners: &[&SweptFrame],
    settings: &StereoSettings,
) -> Vec<f32> {
    let w = reference.width;
    let to_world = reference.to_camera.camera_to_world;
    let (required, tolerance) = (settings.consistent_partners, settings.consistency_tolerance);
    let min_parallax = settings.min_parallax_deg.to_radians().cos();
    depth
        .iter_mut()
        .enumerate()
        .map(|(i, d)| {
            if !(*d > 0.0) {
                return 0.0;
            }
            let ray = to_world * reference.projection.ray((i % w) as f32, (i / w) as f32);
            let point = reference.centre + ray * *d;
            let from_reference = ray.normalize();
            let (mut agree, mut closeness) = (0u32, 0.0f32);
            let mut wide = false;
            for p in partners {
                let from_partner = (point - p.centre).normalize();
                wide |= from_reference.dot(from_partner) <= min_parallax;
                let Some((col, row, expected)) = p.projection.project(p.to_camera.apply(point))
                else {
                    continue;
                };
                if let Some(seen) = p.depth_near(col, row) {
                    let off = (seen - expected).abs() / (tolerance * expected);
                    if off <= 1.0 {
                        agree += 1;
                        closeness += (1.0 - off) * (1.0 - off);
                    }
                }
            }
            if !wide || agree < required {
                *d = 0.0;
                0.0
            } else if required == 0 {
                1.0
            } else {
                closeness / partners.len() as f32
            }
        })
        .collect()
}

/// The depth at which each reference pixel is matched in one pass.
enum Depths<'a> {
    /// One depth for every pixel (a sweep hypothesis).
    Uniform(f32),
    /// A depth per pixel (0: skip the pixel).
    PerPixel(&'a [f32]),
}

/// The reference's rays in a partner's camera frame, one array per axis (so eight pixels load
/// as three lanes).
struct PartnerRays {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

/// A reference frame prepared for matching against its partners: each partner's view of the
/// reference's rays (the point at depth t is a + b·t in the partner's camera frame), the
/// reference's window means and variances, and scratch buffers, so a pass allocates little.
struct Matcher<'a> {
    reference: &'a SweptFrame,
    partners: &'a [&'a SweptFrame],
    views: Vec<(Vec3, PartnerRays)>,
    half: usize,
    i_mean: Vec<f32>,
    i_var: Vec<f32>,
    /// Per row: the window's row sums of the warped partner j, of j² and of i·j, side by
    /// side (3 × width).
    across: Vec<f32>,
    seen: Vec<bool>,
}

impl<'a> Matcher<'a> {
    fn new(
        reference: &'a SweptFrame,
        partners: &'a [&'a SweptFrame],
        half: usize,
        par: &Parallelism,
    ) -> Self {
        let (w, h) = (reference.width, reference.height);
        let n = w * h;
        let to_world = reference.to_camera.camera_to_world;
        let rays: Vec<Vec3> = (0..n)
            .map(|i| to_world * reference.projection.ray((i % w) as f32, (i / w) as f32))
            .collect();
        let views = partners
            .iter()
            .map(|p| {
                let a = p.to_camera.apply(reference.centre);
                let mut b = PartnerRays {
                    x: Vec::with_capacity(n),
                    y: Vec::with_capacity(n),
                    z: Vec::with_capacity(n),
                };
                for r in &rays {
                    let v = p.to_camera.rotation * *r;
                    b.x.push(v.x);
                    b.y.push(v.y);
                    b.z.push(v.z);
                }
                (a, b)
            })
            .collect();
        let mut window = BoxMean::new(w, h, half, reference.wraps());
        let mut i_mean = vec![0.0f32; n];
        window.apply(&reference.grey, &mut i_mean, par);
        let product: Vec<f32> = reference.grey.iter().map(|v| v * v).collect();
        let mut i_var = vec![0.0f32; n];
        window.apply(&product, &mut i_var, par);
        for (v, m) in i_var.iter_mut().zip(&i_mean) {
            *v = (*v - m * m).max(0.0);
        }
        Self {
            reference,
            partners,
            views,
            half,
            i_mean,
            i_var,
            across: vec![0.0; 3 * n],
            seen: vec![false; n],
        }
    }

    /// Sets `score` to the sum over partners of the ZNCC of each pixel's window against the
    /// partner warped at `depths`, and `count` to the partners that see the pixel's point.
    fn score(
        &mut self,
        depths: Depths<'_>,
        score: &mut [f32],
        count: &mut [u8],
        par: &Parallelism,
    ) {
        let reference = self.reference;
        let (w, h) = (reference.width, reference.height);
        let (half, wrap) = (self.half, reference.wraps());
        let grey = &reference.grey;
        score.fill(0.0);
        count.fill(0);
        for ((a, b), partner) in self.views.iter().zip(self.partners) {
            par.for_each_chunk_pair_mut(
                &mut self.across,
                3 * w,
                &mut self.seen,
                w,
                |r, sums, seen_row| {
                    let mut warped = vec![0.0f32; w];
                    let depth_at = |c: usize| match depths {
                        Depths::Uniform(t) => t,
                        Depths::PerPixel(d) => d[r * w + c],
                    };
                    let (bx, by, bz) = (
                        &b.x[r * w..(r + 1) * w],
                        &b.y[r * w..(r + 1) * w],
                        &b.z[r * w..(r + 1) * w],
                    );
                    // Eight pixels at a time through the projection (bit for bit the scalar
                    // one), then each sampled; the row's last pixels one by one.
                    let lanes = w - w % 8;
                    let (ax, ay, az) = (f32x8::splat(a.x), f32x8::splat(a.y), f32x8::splat(a.z));
                    for c0 in (0..lanes).step_by(8) {
                        let t: [f32; 8] = std::array::from_fn(|k| depth_at(c0 + k));
                        let t8 = f32x8::from(t);
                        let load = |v: &[f32]| {
                            f32x8::from(std::array::from_fn::<f32, 8, _>(|k| v[c0 + k]))
                        };
                        let (cols, rows, ok) = project_x8(
                            &partner.projection,
                            ax + load(bx) * t8,
                            ay + load(by) * t8,
                            az + load(bz) * t8,
                        );
                        for k in 0..8 {
                            let v = if t[k] > 0.0 && ok[k] {
                                partner.sample(cols[k], rows[k])
                            } else {
                                None
                            };
                            warped[c0 + k] = v.unwrap_or(0.0);
                            seen_row[c0 + k] = v.is_some();
                        }
                    }
                    for c in lanes..w {
                        let t = depth_at(c);
                        let q = *a + Vec3::new(bx[c], by[c], bz[c]) * t;
                        let v = if t > 0.0 {
                            project(&partner.projection, q)
                                .and_then(|(col, rw)| partner.sample(col, rw))
                        } else {
                            None
                        };
                        warped[c] = v.unwrap_or(0.0);
                        seen_row[c] = v.is_some();
                    }
                    let line = &grey[r * w..(r + 1) * w];
                    let (sum_j, rest) = sums.split_at_mut(w);
                    let (sum_jj, sum_ij) = rest.split_at_mut(w);
                    window_sums_along_row(line, &warped, half, wrap, sum_j, sum_jj, sum_ij);
                },
            );
            let (across, seen) = (&self.across, &self.seen);
            let (i_mean, i_var) = (&self.i_mean, &self.i_var);
            par.for_each_chunk_pair_mut(score, w, count, w, |r, score_row, count_row| {
                let lo = r.saturating_sub(half);
                let hi = (r + half).min(h - 1);
                let rows = (hi - lo + 1) as f32;
                // The window's rows added a whole row at a time (contiguous, so the compiler
                // vectorises it), in the same order for every pixel.
                let mut column = vec![0.0f32; 3 * w];
                for rr in lo..=hi {
                    for (t, v) in column.iter_mut().zip(&across[rr * 3 * w..(rr + 1) * 3 * w]) {
                        *t += v;
                    }
                }
                for c in 0..w {
                    let p = r * w + c;
                    if !seen[p] {
                        continue;
                    }
                    let cols = if wrap {
                        (2 * half + 1) as f32
                    } else {
                        ((c + half).min(w - 1) - c.saturating_sub(half) + 1) as f32
                    };
                    let (j1, j2, ij) = (column[c], column[c + w], column[c + 2 * w]);
                    let inv = 1.0 / (rows * cols);
                    let (j_mean, jj, ij) = (j1 * inv, j2 * inv, ij * inv);
                    let jv = (jj - j_mean * j_mean).max(0.0);
                    let denom = (i_var[p] * jv).sqrt();
                    score_row[c] += if denom > 1e-9 {
                        (ij - i_mean[p] * j_mean) / denom
                    } else {
                        -1.0
                    };
                    count_row[c] += 1;
                }
            });
        }
    }
}

/// The sums of `warped`, of its square and of its product with `line` over each column's
/// window of `2·half + 1` columns (ERP columns wrap round; a pinhole's outside adds nothing),
/// by running sums in `f64` over a padded row: the cost per pixel does not grow with the
/// window, and the rounding of a long run stays far below a window's variance.
fn window_sums_along_row(
    line: &[f32],
    warped: &[f32],
    half: usize,
    wrap: bool,
    sum_j: &mut [f32],
    sum_jj: &mut [f32],
    sum_ij: &mut [f32],
) {
    let w = line.len();
    let n = w + 2 * half;
    let mut padded = vec![(0.0f64, 0.0f64, 0.0f64); n];
    for (p, slot) in padded.iter_mut().enumerate() {
        let c = p as isize - half as isize;
        let c = if wrap {
            Some(c.rem_euclid(w as isize) as usize)
        } else {
            (0..w as isize).contains(&c).then_some(c as usize)
        };
        if let Some(c) = c {
            let (i, j) = (line[c] as f64, warped[c] as f64);
            *slot = (j, j * j, i * j);
        }
    }
    let (mut a, mut b, mut e) = (0.0f64, 0.0f64, 0.0f64);
    for v in &padded[..2 * half + 1] {
        (a, b, e) = (a + v.0, b + v.1, e + v.2);
    }
    for c in 0..w {
        if c > 0 {
            let (add, sub) = (padded[c + 2 * half], padded[c - 1]);
            (a, b, e) = (a + add.0 - sub.0, b + add.1 - sub.1, e + add.2 - sub.2);
        }
        (sum_j[c], sum_jj[c], sum_ij[c]) = (a as f32, b as f32, e as f32);
    }
}

/// Adds `frame` to its stream's `history` of candidate partners, if it adds something (see
/// [`HISTORY`]).
fn remember(history: &mut VecDeque<SweptFrame>, frame: SweptFrame, min_baseline: f32) {
    let apart = |last: &SweptFrame| (last.centre - frame.centre).length() >= 0.5 * min_baseline;
    if frame.wraps() {
        let spaced = history
            .back()
            .is_none_or(|last| apart(last) || last.axis.dot(frame.axis) < SAME_WAY);
        if spaced {
            history.push_back(frame);
            if history.len() > HISTORY {
                history.pop_front();
            }
        }
    } else {
        // A pinhole's partners must look its way, so spacing and capacity are counted among
        // the frames that do.
        let same_way = |h: &SweptFrame| h.axis.dot(frame.axis) >= SAME_WAY;
        let spaced = history.iter().rev().find(|h| same_way(h)).is_none_or(apart);
        if spaced {
            if history.iter().filter(|h| same_way(h)).count() >= HISTORY
                && let Some(oldest) = history.iter().position(same_way)
            {
                history.remove(oldest);
            }
            if history.len() >= PINHOLE_HISTORY {
                history.pop_front();
            }
            history.push_back(frame);
        }
    }
}

/// Multi-view stereo as a depth source of the fusion front door (see the module
/// documentation): the sphere sweep on ERP frames, the plane sweep on pinhole frames.
#[derive(Clone, Debug, Default)]
pub struct StereoDepth {
    settings: StereoSettings,
    history: BTreeMap<u64, VecDeque<SweptFrame>>,
}

impl StereoDepth {
    /// A stereo source with `settings` (checked).
    pub fn new(settings: StereoSettings) -> Result<Self, String> {
        settings.validate()?;
        Ok(Self {
            settings,
            history: BTreeMap::new(),
        })
    }

    /// The partners of `frame` among `history` (see the module documentation).
    fn partners<'h>(
        &self,
        frame: &SweptFrame,
        history: &'h VecDeque<SweptFrame>,
    ) -> Vec<&'h SweptFrame> {
        let s = &self.settings;
        let max_angle = s.max_axis_angle_deg.to_radians().cos();
        let mut candidates: Vec<(f32, usize, &SweptFrame)> = history
            .iter()
            .enumerate()
            .filter(|(_, p)| {
                let b = (p.centre - frame.centre).length();
                let same_kind = std::mem::discriminant(&p.projection)
                    == std::mem::discriminant(&frame.projection)
                    && p.width == frame.width
                    && p.height == frame.height;
                same_kind
                    && b >= s.min_baseline
                    && b <= s.max_baseline
                    && (frame.wraps() || p.axis.dot(frame.axis) >= max_angle)
            })
            .map(|(i, p)| {
                (
                    ((p.centre - frame.centre).length() - s.baseline).abs(),
                    i,
                    p,
                )
            })
            .collect();
        // Nearest the target baseline first; of equals, the most recent.
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
        let mut chosen: Vec<&SweptFrame> = Vec::new();
        for (_, _, p) in candidates {
            if chosen.len() == s.neighbours as usize {
                break;
            }
            if chosen
                .iter()
                .all(|q| (q.centre - p.centre).length() >= s.min_baseline)
            {
                chosen.push(p);
            }
        }
        chosen
    }

    /// The matching cost volume of `reference` against `partners` (pixel-major,
    /// `hypotheses` a pixel).
    fn cost_volume(
        &self,
        reference: &SweptFrame,
        partners: &[&SweptFrame],
        par: &Parallelism,
    ) -> Vec<f32> {
        let s = &self.settings;
        let (w, n) = (reference.width, reference.grey.len());
        let d = s.hypotheses as usize;
        let mut matcher = Matcher::new(reference, partners, s.window as usize, par);
        let min_var = s.min_texture * s.min_texture;
        let (inv_near, inv_far) = (1.0 / s.min_depth, 1.0 / s.max_depth);
        let step = (inv_near - inv_far) / (d - 1) as f32;
        let mut cost = vec![0.0f32; n * d];
        let mut score = vec![0.0f32; n];
        let mut count = vec![0u8; n];
        for k in 0..d {
            let depth = 1.0 / (inv_far + step * k as f32);
            matcher.score(Depths::Uniform(depth), &mut score, &mut count, par);
            let (score, count, i_var) = (&score, &count, &matcher.i_var);
            par.for_each_chunk_mut(&mut cost, w * d, |r, row| {
                for c in 0..w {
                    let p = r * w + c;
                    row[c * d + k] = if i_var[p] < min_var || count[p] == 0 {
                        1.0
                    } else {
                        1.0 - score[p] / count[p] as f32
                    };
                }
            });
        }
        cost
    }

    /// Refines `coarse` (inverse depths at `reference`'s resolution, 0 = none) within one
    /// coarse step either way: `refine_hypotheses` offsets, each pixel's window warped at its
    /// own neighbours' depths plus the offset (so slanted surfaces keep their slant), the best
    /// mean ZNCC over the partners refined by a parabola. A pixel whose best lies at the band's
    /// edge keeps its coarse depth. Returns depths (0 = none).
    fn refine(
        &self,
        reference: &SweptFrame,
        partners: &[&SweptFrame],
        coarse: &[f32],
        band: f32,
        par: &Parallelism,
    ) -> Vec<f32> {
        let s = &self.settings;
        let n = reference.grey.len();
        let m = s.refine_hypotheses as usize;
        let mid = (m - 1) / 2;
        let offset = |j: f32| (j - mid as f32) * band / mid as f32;
        let mut matcher = Matcher::new(reference, partners, s.window as usize, par);
        let mut scores = vec![f32::NEG_INFINITY; m * n];
        let mut depth = vec![0.0f32; n];
        let mut score = vec![0.0f32; n];
        let mut count = vec![0u8; n];
        for j in 0..m {
            let o = offset(j as f32);
            for (t, inv) in depth.iter_mut().zip(coarse) {
                let v = inv + o;
                *t = if *inv > 0.0 && v > 0.0 { 1.0 / v } else { 0.0 };
            }
            matcher.score(Depths::PerPixel(&depth), &mut score, &mut count, par);
            for ((out, sc), ct) in scores[j * n..(j + 1) * n]
                .iter_mut()
                .zip(&score)
                .zip(&count)
            {
                if *ct > 0 {
                    *out = sc / *ct as f32;
                }
            }
        }
        (0..n)
            .map(|p| {
                if !(coarse[p] > 0.0) {
                    return 0.0;
                }
                let at = |j: usize| scores[j * n + p];
                let (mut best, mut value) = (mid, at(mid));
                for j in 0..m {
                    if at(j) > value {
                        (best, value) = (j, at(j));
                    }
                }
                if !value.is_finite() || best == 0 || best + 1 == m {
                    return 1.0 / coarse[p];
                }
                let (l, c, r) = (at(best - 1), value, at(best + 1));
                let curvature = l - 2.0 * c + r;
                let shift = if curvature < 0.0 {
                    (0.5 * (l - r) / curvature).clamp(-0.5, 0.5)
                } else {
                    0.0
                };
                let inv = coarse[p] + offset(best as f32 + shift);
                if inv > 0.0 { 1.0 / inv } else { 0.0 }
            })
            .collect()
    }

    /// The depth of every pixel of `reference` (at the swept resolution, 0 = none) from
    /// `partners`, before the consistency check.
    fn sweep(
        &self,
        reference: &SweptFrame,
        partners: &[&SweptFrame],
        par: &Parallelism,
    ) -> Vec<f32> {
        let s = &self.settings;
        let (w, h) = (reference.width, reference.height);
        let d = s.hypotheses as usize;
        let cost = self.cost_volume(reference, partners, par);
        let total = aggregate(&cost, w, h, d, s.smoothness_small, s.smoothness_large, par);
        drop(cost);
        let (inv_near, inv_far) = (1.0 / s.min_depth, 1.0 / s.max_depth);
        let step = (inv_near - inv_far) / (d - 1) as f32;
        let mut depth = vec![0.0f32; w * h];
        par.for_each_chunk_mut(&mut depth, w, |r, row| {
            for (c, out) in row.iter_mut().enumerate() {
                let v = &total[(r * w + c) * d..(r * w + c + 1) * d];
                let (mut k, mut best) = (0, f32::INFINITY);
                for (i, x) in v.iter().enumerate() {
                    if *x < best {
                        (k, best) = (i, *x);
                    }
                }
                if k == 0 || k + 1 == d {
                    continue;
                }
                let second = v
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| i.abs_diff(k) > 1)
                    .map(|(_, x)| *x)
                    .fold(f32::INFINITY, f32::min);
                if best > (1.0 - s.uniqueness) * second {
                    continue;
                }
                let (l, m, rr) = (v[k - 1], best, v[k + 1]);
                let curvature = l - 2.0 * m + rr;
                let offset = if curvature > 0.0 {
                    (0.5 * (l - rr) / curvature).clamp(-0.5, 0.5)
                } else {
                    0.0
                };
                *out = 1.0 / (inv_far + step * (k as f32 + offset));
            }
        });
        depth
    }
}

impl DepthEstimator for StereoDepth {
    fn name(&self) -> &str {
        "stereo"
    }

    fn estimate(
        &mut self,
        image: &PosedImage<'_>,
        key: FrameKey,
        parallelism: &Parallelism,
    ) -> Result<Option<EstimatedDepth>, DepthError> {
        let Some(colour) = image.colour else {
            return Err(DepthError::MissingInput {
                source_name: self.name().to_string(),
                what: "colour",
            });
        };
        let (width, height) = (
            image.projection.width() as usize,
            image.projection.height() as usize,
        );
        let s = self.settings.downsample as usize;
        let least = 2 * self.settings.window as usize + 2;
        if width / s < least || height / s < least {
            return Err(DepthError::Estimator {
                source_name: self.name().to_string(),
                message: format!(
                    "a {width}×{height} frame is too small for a {}-pixel window at 1/{s} resolution; lower `downsample` or `window`",
                    2 * self.settings.window + 1
                ),
            });
        }
        let mut frame = SweptFrame::of(image, colour, s);
        let fine_factor = s / 2;
        if self.settings.refine_hypotheses > 0 && fine_factor >= 1 {
            frame.finer = Some(Box::new(SweptFrame::of(image, colour, fine_factor)));
        }
        let empty = VecDeque::new();
        let history = self.history.get(&key.stream).unwrap_or(&empty);
        let partners = self.partners(&frame, history);
        let mut depth = vec![0.0f32; width * height];
        let mut weight = vec![0.0f32; width * height];
        if !partners.is_empty() {
            let raw = self.sweep(&frame, &partners, parallelism);
            let fine_partners: Vec<&SweptFrame> =
                partners.iter().filter_map(|p| p.finer.as_deref()).collect();
            let (out, factor, kept, confidence) = match frame.finer.as_deref() {
                Some(fine) if fine_partners.len() == partners.len() => {
                    let (cw, fw) = (frame.width, fine.width);
                    let coarse: Vec<f32> = (0..fine.grey.len())
                        .map(|i| {
                            let (r, c) = ((i / fw) * fine_factor / s, (i % fw) * fine_factor / s);
                            let d = if r < frame.height && c < cw {
                                raw[r * cw + c]
                            } else {
                                0.0
                            };
                            if d > 0.0 { 1.0 / d } else { 0.0 }
                        })
                        .collect();
                    let st = &self.settings;
                    let band =
                        (1.0 / st.min_depth - 1.0 / st.max_depth) / (st.hypotheses - 1) as f32;
                    let refined = self.refine(fine, &fine_partners, &coarse, band, parallelism);
                    let mut kept = refined.clone();
                    let confidence = consistency(fine, &mut kept, &fine_partners, st);
                    (Some(refined), fine_factor, kept, confidence)
                }
                _ => {
                    let mut kept = raw.clone();
                    let confidence = consistency(&frame, &mut kept, &partners, &self.settings);
                    (None, s, kept, confidence)
                }
            };
            frame.depth = raw;
            let (gw, gh) = match (&out, frame.finer.as_deref()) {
                (Some(_), Some(fine)) => (fine.width, fine.height),
                _ => (frame.width, frame.height),
            };
            if let (Some(refined), Some(fine)) = (out, frame.finer.as_deref_mut()) {
                fine.depth = refined;
            }
            for (i, (d, c)) in depth.iter_mut().zip(weight.iter_mut()).enumerate() {
                let (r, col) = ((i / width) / factor, (i % width) / factor);
                if r < gh && col < gw {
                    *d = kept[r * gw + col];
                    *c = confidence[r * gw + col];
                }
            }
        }
        // Frames closer than half the shortest baseline to the last one kept add nothing a
        // partner needs; skipping them stretches the history over a longer path.
        let history = self.history.entry(key.stream).or_default();
        remember(history, frame, self.settings.min_baseline);
        Ok(Some(EstimatedDepth {
            depth,
            weight: Some(weight),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth::DepthModel;
    use glam::DVec3;
    use panofleet_engine::camera::CameraPlacement;
    use panofleet_render::CameraPose;

    /// Grey level of a value-noise texture on a 12 cm lattice (smooth between lattice points).
    fn texture(p: Vec3) -> f32 {
        let hash = |x: i32, y: i32, z: i32| {
            let mut h = (x as u32).wrapping_mul(0x8da6_b343)
                ^ (y as u32).wrapping_mul(0xd816_3841)
                ^ (z as u32).wrapping_mul(0xcb1a_b31f);
            h ^= h >> 13;
            h = h.wrapping_mul(0x5bd1_e995);
            (h >> 8) as f32 / (1u32 << 24) as f32
        };
        let q = p / 0.12;
        let f = q.floor();
        let t = q - f;
        let t = t * t * (Vec3::splat(3.0) - 2.0 * t);
        let (x, y, z) = (f.x as i32, f.y as i32, f.z as i32);
        let mut v = 0.0;
        for (dx, wx) in [(0, 1.0 - t.x), (1, t.x)] {
            for (dy, wy) in [(0, 1.0 - t.y), (1, t.y)] {
                for (dz, wz) in [(0, 1.0 - t.z), (1, t.z)] {
                    v += wx * wy * wz * hash(x + dx, y + dy, z + dz);
                }
            }
        }
        0.15 + 0.7 * v
    }

    /// The distance along unit ray `d` from `o` to the first surface: the inside of the room
    /// x ∈ [−3, 3], y ∈ [−2.5, 2.5], z ∈ [0, 2.6] (metres), and, when `with_box`, the outside
    /// of a box x ∈ [1, 1.6], y ∈ [−0.4, 0.4], z ∈ [0, 0.9] standing in it.
    fn hit(o: Vec3, d: Vec3, with_box: bool) -> f32 {
        let (lo, hi) = (Vec3::new(-3.0, -2.5, 0.0), Vec3::new(3.0, 2.5, 2.6));
        let mut t = f32::INFINITY;
        for k in 0..3 {
            if d[k] > 1e-6 {
                t = t.min((hi[k] - o[k]) / d[k]);
            } else if d[k] < -1e-6 {
                t = t.min((lo[k] - o[k]) / d[k]);
            }
        }
        if with_box {
            let (blo, bhi) = (Vec3::new(1.0, -0.4, 0.0), Vec3::new(1.6, 0.4, 0.9));
            let (mut near, mut far) = (0.0f32, f32::INFINITY);
            for k in 0..3 {
                if d[k].abs() < 1e-9 {
                    if o[k] < blo[k] || o[k] > bhi[k] {
                        far = -1.0;
                    }
                    continue;
                }
                let (a, b) = ((blo[k] - o[k]) / d[k], (bhi[k] - o[k]) / d[k]);
                near = near.max(a.min(b));
                far = far.min(a.max(b));
            }
            if near <= far && near > 0.0 {
                t = t.min(near);
            }
        }
        t
    }

    /// A frame of `projection` at `pose` of the textured room: colour and the true depth of
    /// every pixel (the projection's depth kind).
    fn render(projection: &Projection, pose: &CameraPose, with_box: bool) -> (Vec<u8>, Vec<f32>) {
        let o = pose.camera_to_world.w_axis.truncate().as_vec3();
        let r = pose.rotation().as_mat3();
        let mut rgb = Vec::new();
        let mut depth = Vec::new();
        for row in 0..projection.height() {
            for col in 0..projection.width() {
                let ray = projection.ray(col as f32, row as f32);
                let d = r * ray.normalize();
                let t = hit(o, d, with_box);
                let g = (texture(o + d * t) * 255.0).round() as u8;
                rgb.extend_from_slice(&[g, g, g]);
                depth.push(t / ray.length());
            }
        }
        (rgb, depth)
    }

    fn pose(x: f64, y: f64, yaw: f64) -> CameraPose {
        CameraPose::level(&CameraPlacement {
            position: DVec3::new(x, y, 1.2),
            yaw,
        })
    }

    fn erp() -> Projection {
        Projection::Equirectangular {
            width: 256,
            height: 128,
        }
    }

    fn pinhole() -> Projection {
        Projection::Pinhole(PinholeIntrinsics {
            fx: 96.0,
            fy: 96.0,
            cx: 95.5,
            cy: 71.5,
            width: 192,
            height: 144,
        })
    }

    /// Runs `settings` over frames at `positions` (facing `yaw`); the last frame's
    /// (estimate, weight, truth).
    fn sweep_last(
        projection: Projection,
        settings: StereoSettings,
        positions: &[(f64, f64)],
        yaw: f64,
        with_box: bool,
        threads: usize,
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let mut stereo = StereoDepth::new(settings).unwrap();
        let par = Parallelism::with_threads(threads);
        let mut last = Default::default();
        for (k, &(x, y)) in positions.iter().enumerate() {
            let pose = pose(x, y, yaw);
            let (rgb, truth) = render(&projection, &pose, with_box);
            let image = PosedImage {
                projection,
                pose,
                depth: &[],
                colour: Some(&rgb),
                labels: None,
            };
            let key = FrameKey {
                stream: 0,
                image: k as u64,
            };
            let out = stereo.estimate(&image, key, &par).unwrap().unwrap();
            if k == 0 {
                assert!(
                    out.depth.iter().all(|d| *d == 0.0),
                    "a first frame has no partner"
                );
            }
            last = (out.depth, out.weight.unwrap(), truth);
        }
        last
    }

    /// (share of pixels kept, AbsRel, share within δ < 1.25) of `depth` against `truth`.
    fn score(depth: &[f32], truth: &[f32]) -> (f64, f64, f64) {
        let kept: Vec<f32> = depth
            .iter()
            .zip(truth)
            .filter(|(d, _)| **d > 0.0)
            .map(|(d, t)| (d - t).abs() / t)
            .collect();
        let share = kept.len() as f64 / depth.len() as f64;
        let abs_rel = kept.iter().map(|e| *e as f64).sum::<f64>() / kept.len().max(1) as f64;
        let within = kept.iter().filter(|e| **e < 0.25).count() as f64 / kept.len().max(1) as f64;
        (share, abs_rel, within)
    }

    const PATH: [(f64, f64); 4] = [(0.0, 0.0), (0.25, 0.1), (0.1, 0.3), (-0.1, 0.05)];

    #[test]
    fn the_sphere_sweep_recovers_a_textured_room_and_a_box() {
        let settings = StereoSettings {
            downsample: 2,
            ..StereoSettings::default()
        };
        let (depth, weight, truth) = sweep_last(erp(), settings, &PATH, 0.3, true, 1);
        let (share, abs_rel, within) = score(&depth, &truth);
        eprintln!("ERP: kept {share:.3}, AbsRel {abs_rel:.4}, δ<1.25 {within:.3}");
        assert!(share > 0.7, "kept {share:.3} of the pixels");
        assert!(abs_rel < 0.05, "AbsRel {abs_rel:.4}");
        assert!(within > 0.95, "δ<1.25 on {within:.3}");
        assert!(
            depth
                .iter()
                .zip(&weight)
                .all(|(d, w)| (*d > 0.0) == (*w > 0.0)),
            "a kept depth has a weight, a dropped one none"
        );
    }

    #[test]
    fn the_plane_sweep_recovers_a_textured_room_and_a_box() {
        let settings = StereoSettings {
            downsample: 1,
            ..StereoSettings::default()
        };
        // Facing the box (+x), moving across the view.
        let path = [(-1.0, 0.0), (-1.0, 0.25), (-1.1, -0.1), (-0.9, 0.1)];
        let (depth, _, truth) = sweep_last(pinhole(), settings, &path, 0.0, true, 1);
        let (share, abs_rel, within) = score(&depth, &truth);
        eprintln!("pinhole: kept {share:.3}, AbsRel {abs_rel:.4}, δ<1.25 {within:.3}");
        assert!(share > 0.6, "kept {share:.3} of the pixels");
        assert!(abs_rel < 0.05, "AbsRel {abs_rel:.4}");
        assert!(within > 0.95, "δ<1.25 on {within:.3}");
    }

    #[test]
    fn the_sweep_is_the_same_for_any_thread_count() {
        let settings = StereoSettings::default();
        let one = sweep_last(erp(), settings, &PATH, 0.3, true, 1);
        for threads in [2, 4] {
            let many = sweep_last(erp(), settings, &PATH, 0.3, true, threads);
            let same =
                |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(
                same(&one.0, &many.0) && same(&one.1, &many.1),
                "{threads} threads"
            );
        }
    }

    #[test]
    fn eight_lane_projection_is_the_scalar_one_bit_for_bit() {
        // Points all round the camera, on its axes, at its centre, behind a pinhole and NaN.
        let mut points = vec![
            Vec3::ZERO,
            Vec3::X,
            -Vec3::X,
            Vec3::Y,
            -Vec3::Y,
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(0.0, 0.0, -0.0),
            Vec3::new(f32::NAN, 1.0, 1.0),
            Vec3::new(1e-30, -1e-30, 1e-30),
        ];
        let mut x = 0.1234f32;
        for _ in 0..400 {
            // A cheap deterministic scatter over [-3, 3]³.
            let mut next = || {
                x = (x * 997.0 + 0.618).fract();
                6.0 * x - 3.0
            };
            points.push(Vec3::new(next(), next(), next()));
        }
        for projection in [erp(), pinhole()] {
            for chunk in points.chunks(8) {
                let lane = |k: usize| chunk.get(k).copied().unwrap_or(Vec3::ONE);
                let lanes = |f: fn(Vec3) -> f32| {
                    f32x8::from(std::array::from_fn::<f32, 8, _>(|k| f(lane(k))))
                };
                let (cols, rows, ok) =
                    project_x8(&projection, lanes(|p| p.x), lanes(|p| p.y), lanes(|p| p.z));
                for k in 0..8 {
                    match project(&projection, lane(k)) {
                        Some((c, r)) => {
                            assert!(ok[k], "{:?}", lane(k));
                            assert_eq!(c.to_bits(), cols[k].to_bits(), "{:?}", lane(k));
                            assert_eq!(r.to_bits(), rows[k].to_bits(), "{:?}", lane(k));
                        }
                        None => assert!(!ok[k], "{:?}", lane(k)),
                    }
                }
            }
        }
    }

    #[test]
    fn running_window_sums_equal_the_window_added_up() {
        let w = 23;
        let line: Vec<f32> = (0..w).map(|c| ((c * 7919) % 101) as f32 / 100.0).collect();
        let warped: Vec<f32> = (0..w).map(|c| ((c * 104729) % 97) as f32 / 96.0).collect();
        for (half, wrap) in [(1, false), (3, false), (3, true), (5, true)] {
            let (mut a, mut b, mut e) = (vec![0.0; w], vec![0.0; w], vec![0.0; w]);
            window_sums_along_row(&line, &warped, half, wrap, &mut a, &mut b, &mut e);
            for c in 0..w {
                let (mut ja, mut jb, mut je) = (0.0f64, 0.0f64, 0.0f64);
                for t in c as isize - half as isize..=(c + half) as isize {
                    let cc = if wrap {
                        t.rem_euclid(w as isize) as usize
                    } else if (0..w as isize).contains(&t) {
                        t as usize
                    } else {
                        continue;
                    };
                    let j = warped[cc] as f64;
                    (ja, jb, je) = (ja + j, jb + j * j, je + line[cc] as f64 * j);
                }
                for (got, want) in [(a[c], ja), (b[c], jb), (e[c], je)] {
                    assert!(
                        (got as f64 - want).abs() < 1e-5,
                        "half {half}, wrap {wrap}, column {c}: {got} against {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn four_views_in_one_stream_keep_partners_a_metre_back_in_every_direction() {
        // A 360° camera's four views walking 2 cm a frame, all in one stream: each direction
        // keeps its own spaced frames, so the views reach back as far as an ERP would.
        let mut history = VecDeque::new();
        let blank = vec![128u8; 16 * 12 * 3];
        let k = PinholeIntrinsics::from_fov(16, 12, 1.5, 1.2);
        for step in 0..400 {
            for view in 0..4 {
                let yaw = view as f64 * std::f64::consts::FRAC_PI_2;
                let image = PosedImage {
                    projection: Projection::Pinhole(k),
                    pose: pose(0.02 * step as f64, 0.0, yaw),
                    depth: &[],
                    colour: Some(&blank),
                    labels: None,
                };
                remember(&mut history, SweptFrame::of(&image, &blank, 1), 0.08);
            }
        }
        assert!(history.len() <= PINHOLE_HISTORY);
        let newest: Vec<&SweptFrame> = history.iter().rev().take(4).collect();
        for view in newest {
            let reach = history
                .iter()
                .filter(|h| h.axis.dot(view.axis) >= SAME_WAY)
                .map(|h| (h.centre - view.centre).length())
                .fold(0.0f32, f32::max);
            assert!(reach >= 1.0, "a direction reaches back only {reach} m");
        }
        // An ERP stream keeps its last 32 spaced frames, as before.
        let mut erp_history = VecDeque::new();
        let erp_colour = vec![128u8; 256 * 128 * 3];
        for step in 0..100 {
            let image = PosedImage {
                projection: erp(),
                pose: pose(0.02 * step as f64, 0.0, 0.0),
                depth: &[],
                colour: Some(&erp_colour),
                labels: None,
            };
            remember(
                &mut erp_history,
                SweptFrame::of(&image, &erp_colour, 1),
                0.08,
            );
        }
        assert_eq!(erp_history.len(), HISTORY);
    }

    #[test]
    fn consistency_removes_a_planted_outlier() {
        let projection = Projection::Equirectangular {
            width: 64,
            height: 32,
        };
        let frame = |x: f64, with_depth: bool| {
            let pose = pose(x, 0.0, 0.0);
            let (rgb, truth) = render(&projection, &pose, false);
            let image = PosedImage {
                projection,
                pose,
                depth: &[],
                colour: Some(&rgb),
                labels: None,
            };
            let mut f = SweptFrame::of(&image, &rgb, 1);
            if with_depth {
                f.depth = truth.clone();
            }
            (f, truth)
        };
        let (reference, truth) = frame(0.0, false);
        let (a, _) = frame(0.2, true);
        let (b, _) = frame(-0.2, true);
        let mut depth = truth.clone();
        let planted = 16 * 64 + 20;
        depth[planted] *= 0.7;
        let settings = StereoSettings {
            min_parallax_deg: 0.0,
            consistent_partners: 1,
            consistency_tolerance: 0.05,
            ..StereoSettings::default()
        };
        let weight = consistency(&reference, &mut depth, &[&a, &b], &settings);
        assert_eq!(depth[planted], 0.0, "the outlier is dropped");
        let kept = depth.iter().filter(|d| **d > 0.0).count();
        assert!(kept * 10 > depth.len() * 9, "the true depths stay: {kept}");
        assert_eq!(weight[planted], 0.0);
        assert!(weight[0] > 0.0);
    }

    /// Distance from `p` to the nearest surface of the test room and its box.
    fn surface_distance(p: Vec3) -> f32 {
        let (lo, hi) = (Vec3::new(-3.0, -2.5, 0.0), Vec3::new(3.0, 2.5, 2.6));
        let mut d = f32::INFINITY;
        for k in 0..3 {
            d = d.min((p[k] - lo[k]).abs()).min((hi[k] - p[k]).abs());
        }
        let (blo, bhi) = (Vec3::new(1.0, -0.4, 0.0), Vec3::new(1.6, 0.4, 0.9));
        let outside = (blo - p).max(p - bhi).max(Vec3::ZERO);
        let inside = (blo - p).max(p - bhi).max_element().min(0.0);
        d.min(outside.length() + inside.abs())
    }

    #[test]
    fn a_colour_folder_with_tum_poses_fuses_end_to_end() {
        use crate::mesh::ColouredMesh;
        use crate::sequence_fusion::{FuseOptions, fuse_sequence};
        use crate::{MeshOptions, TsdfConfig, extract_mesh};
        let root =
            std::env::temp_dir().join(format!("panofleet-stereo-tum-{}", std::process::id()));
        let dir = root.join("erp");
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(dir.join("color")).unwrap();
        let projection = erp();
        let mut tum = String::from("# timestamp tx ty tz qx qy qz qw\n");
        let path = [
            (-0.6, -0.2),
            (-0.35, -0.1),
            (-0.1, 0.0),
            (0.15, 0.1),
            (0.4, 0.2),
            (0.65, 0.3),
        ];
        for (i, &(x, y)) in path.iter().enumerate() {
            let pose = pose(x, y, 0.3);
            let (rgb, _) = render(&projection, &pose, true);
            image::RgbImage::from_raw(projection.width(), projection.height(), rgb)
                .unwrap()
                .save(dir.join("color").join(format!("{i:08}.png")))
                .unwrap();
            let (_, q, t) = pose.camera_to_world.to_scale_rotation_translation();
            tum.push_str(&format!(
                "{}.0 {} {} {} {} {} {} {}\n",
                i, t.x, t.y, t.z, q.x, q.y, q.z, q.w
            ));
        }
        std::fs::write(dir.join("trajectory.tum"), &tum).unwrap();
        let par = Parallelism::with_threads(2);
        let mut options = FuseOptions {
            volume: TsdfConfig::with_voxel_size(0.05),
            depth: DepthModel::Stereo(StereoSettings {
                downsample: 2,
                ..StereoSettings::default()
            }),
            ..FuseOptions::default()
        };
        let (volume, report) = fuse_sequence(&root, &options, &par, &mut |_, _| {}).unwrap();
        assert_eq!(report.frames, path.len());
        let mesh: ColouredMesh = extract_mesh(&volume, &MeshOptions::default(), &par);
        assert!(
            mesh.positions.len() > 1000,
            "{} vertices",
            mesh.positions.len()
        );
        // Six small frames, the first two without partners: most of the surface lies on the
        // room (a wrong pose convention puts almost none there).
        let near = mesh
            .positions
            .iter()
            .filter(|v| surface_distance(**v) < 0.1)
            .count();
        assert!(
            near * 10 > mesh.positions.len() * 7,
            "{near} of {} vertices within 10 cm of the room",
            mesh.positions.len()
        );
        // Depth that is not there cannot be read; a trajectory that misses frames is named.
        options.depth = DepthModel::GroundTruth;
        let e = fuse_sequence(&root, &options, &par, &mut |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("--depth stereo"), "{e}");
        let short: String = tum.lines().take(4).map(|l| format!("{l}\n")).collect();
        std::fs::write(dir.join("trajectory.tum"), short).unwrap();
        options.depth = DepthModel::Stereo(StereoSettings::default());
        let e = fuse_sequence(&root, &options, &par, &mut |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("3 poses for 6 frames"), "{e}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn settings_and_inputs_are_checked() {
        let bad = StereoSettings {
            hypotheses: 1,
            ..Default::default()
        };
        assert!(StereoDepth::new(bad).unwrap_err().contains("hypotheses"));
        let bad = StereoSettings {
            neighbours: 2,
            consistent_partners: 3,
            ..Default::default()
        };
        assert!(
            StereoDepth::new(bad)
                .unwrap_err()
                .contains("consistent_partners")
        );
        let mut stereo = StereoDepth::default();
        let image = PosedImage {
            projection: erp(),
            pose: pose(0.0, 0.0, 0.0),
            depth: &[],
            colour: None,
            labels: None,
        };
        let key = FrameKey {
            stream: 0,
            image: 0,
        };
        let e = stereo
            .estimate(&image, key, &Parallelism::serial())
            .unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
    }
}
