//! Projective TSDF integration (Curless & Levoy 1996; KinectFusion, Newcombe et al. 2011;
//! voxel hashing, Nießner et al. 2013), as Open3D's VoxelBlockGrid and voxblox's "simple"
//! integrator do it, for pinhole frames (z-depth) and straight from equirectangular frames
//! (range along the ray, each voxel projected to longitude / latitude as LiDAR range-image
//! fusion does; no cube conversion).
//!
//! Per frame: (1) allocation — for every valid depth pixel's ray segment from depth −
//! truncation to depth + truncation, the blocks of the box spanned by the block of its near
//! end and the block of its far end (every block the segment crosses, plus, where it crosses
//! near a block edge, the one or few blocks diagonal to the crossing; a segment inside the
//! previous pixel's box adds nothing), merged, sorted and deduplicated, missing blocks
//! allocated in key order;
//! (2) with free-space carving, every allocated block that some ray may pass in front of its
//! surface is added (a conservative footprint test against a tile-wise maximum of the depth
//! image); (3) update — in parallel over blocks, each block's 512 voxels by exactly one task:
//! a voxel is projected to its nearest pixel, the signed distance is the pixel's depth minus
//! the voxel's (z-depth for a pinhole, as Open3D; range for an ERP), voxels more than one
//! truncation behind the surface are left alone, the rest get tsdf = min(sdf, trunc)/trunc
//! folded into a weighted running mean. The result is bit-identical for any thread count.
//!
//! Over the usual size on purpose: one concept (the steps every frame takes, allocation, carving,
//! the projective update, shared by both projections); a quarter of it is its tests.

use glam::{Vec3, Vec3A};
use panofleet_engine::resources::Parallelism;
use serde::{Deserialize, Serialize};
use wide::f32x8;

use super::frame::{DepthFrame, FrameError, Projection, WorldToCamera};
use super::volume::{BLOCK_SIDE, BlockKey, TsdfVolume, VoxelBlock, voxel_index};
use panofleet_render::PinholeIntrinsics;

/// How much one observation counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Weighting {
    /// Every observation weighs 1 (KinectFusion, Open3D's VoxelBlockGrid).
    #[default]
    Constant,
    /// 1/d² for measured depth d, falling linearly to 0 from one voxel to one truncation
    /// behind the surface (voxblox's weighting with its drop-off).
    InverseSquareDepth,
}

/// Which pixel a voxel that projects to continuous coordinates (u, v) reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PixelLookup {
    /// The nearest pixel, ⌊u + 0.5⌋ (pixel centres at integers, docs/capture.md).
    #[default]
    Nearest,
    /// ⌊u⌋, as Open3D's VoxelBlockGrid does (half a pixel off under that convention); only
    /// for comparisons with it. Pinhole frames only.
    Truncate,
}

/// Integration settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrationOptions {
    /// Depths below this are ignored, metres (default 0).
    pub min_depth: f32,
    /// Depths above this are ignored, metres (default 10).
    pub max_depth: f32,
    /// Observation weight.
    pub weighting: Weighting,
    /// Also update allocated blocks between the camera and the measured surfaces, so that
    /// something seen once (a passing robot, the camera operator) is pushed towards free space
    /// by later frames that see past it (default off).
    pub carve_free_space: bool,
    /// Pixel lookup of pinhole frames (default nearest).
    pub pixel_lookup: PixelLookup,
}

impl Default for IntegrationOptions {
    fn default() -> Self {
        Self {
            min_depth: 0.0,
            max_depth: 10.0,
            weighting: Weighting::Constant,
            carve_free_space: false,
            pixel_lookup: PixelLookup::Nearest,
        }
    }
}

/// What one integration did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct IntegrationStats {
    /// Pixels with a usable depth.
    pub valid_pixels: usize,
    /// Blocks allocated by this frame.
    pub new_blocks: usize,
    /// Blocks in the truncation band of this frame.
    pub band_blocks: usize,
    /// Further allocated blocks updated by free-space carving.
    pub carved_blocks: usize,
    /// Voxels whose value changed.
    pub updated_voxels: usize,
}

/// Rows of the depth image per allocation task.
const ROWS_PER_TASK: usize = 16;
/// Blocks per update task.
const BLOCKS_PER_TASK: usize = 4;
/// Side of the tiles of the carving footprint test, pixels.
const TILE: usize = 16;

/// Per-pixel rays of a frame in the camera frame, as separable tables.
struct RayTables {
    /// Pinhole: (x − cx)/fx per column; ERP: (sin λ, cos λ) per column.
    cols: Vec<(f32, f32)>,
    /// Pinhole: (y − cy)/fy per row; ERP: (sin φ, cos φ) per row.
    rows: Vec<(f32, f32)>,
    erp: bool,
}

impl RayTables {
    fn new(p: &Projection) -> Self {
        match p {
            Projection::Pinhole(k) => Self {
                cols: (0..k.width)
                    .map(|c| (((c as f64 - k.cx) / k.fx) as f32, 0.0))
                    .collect(),
                rows: (0..k.height)
                    .map(|r| (((r as f64 - k.cy) / k.fy) as f32, 0.0))
                    .collect(),
                erp: false,
            },
            Projection::Equirectangular { width, height } => Self {
                cols: (0..*width)
                    .map(|c| {
                        let lon = ((c as f64 + 0.5) / *width as f64 - 0.5) * std::f64::consts::TAU;
                        let (s, co) = lon.sin_cos();
                        (s as f32, co as f32)
                    })
                    .collect(),
                rows: (0..*height)
                    .map(|r| {
                        let lat = (0.5 - (r as f64 + 0.5) / *height as f64) * std::f64::consts::PI;
                        let (s, co) = lat.sin_cos();
                        (s as f32, co as f32)
                    })
                    .collect(),
                erp: true,
            },
        }
    }

    /// Camera-frame ray of pixel (c, r), scaled so that ray · depth is the point.
    #[inline]
    fn ray(&self, c: usize, r: usize) -> Vec3 {
        let (a, b) = self.cols[c];
        let (s, co) = self.rows[r];
        if self.erp {
            Vec3::new(co * a, -s, co * b)
        } else {
            Vec3::new(a, s, 1.0)
        }
    }
}

/// ⌊v⌋ per component, inline (`f32::floor` is a libm call without SSE 4.1); values beyond
/// the i32 range saturate, and such keys are rejected later as out of range.
#[inline]
fn floor_i32(v: Vec3) -> glam::IVec3 {
    let f = |x: f32| {
        let i = x as i32;
        if (i as f32) > x { i - 1 } else { i }
    };
    glam::IVec3::new(f(v.x), f(v.y), f(v.z))
}

/// atan2(y, x) in radians to within 1e-5 (Abramowitz & Stegun 4.4.49's degree-9 polynomial
/// for atan on [0, 1], extended by symmetry); an ERP pixel spans 3·10⁻³ rad at 1920 columns.
/// Plain arithmetic, so the result is the same on every thread.
#[inline]
pub fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if !(den > 0.0) {
        return if x < 0.0 && y.is_sign_positive() {
            PI
        } else if x < 0.0 {
            -PI
        } else {
            0.0f32.copysign(y)
        };
    }
    let t = num / den;
    let t2 = t * t;
    let mut a = t
        * (0.999_866
            + t2 * (-0.330_299_5 + t2 * (0.180_141 + t2 * (-0.085_133 + t2 * 0.020_835_1))));
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

/// [`fast_atan2`] of eight lanes at once, bit for bit the scalar result in every lane: the
/// same operations in the same order, the branches as selects; lanes with both arguments 0
/// (or NaN) take the scalar function's special values.
#[inline]
pub(crate) fn fast_atan2_x8(y: f32x8, x: f32x8) -> f32x8 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay.simd_gt(ax);
    let num = swap.select(ax, ay);
    let den = swap.select(ay, ax);
    let t = num / den;
    let t2 = t * t;
    let c = |v: f32| f32x8::splat(v);
    let mut a = t
        * (c(0.999_866)
            + t2 * (c(-0.330_299_5)
                + t2 * (c(0.180_141) + t2 * (c(-0.085_133) + t2 * c(0.020_835_1)))));
    a = swap.select(c(FRAC_PI_2) - a, a);
    a = x.simd_lt(f32x8::ZERO).select(c(PI) - a, a);
    let mut out = y.simd_lt(f32x8::ZERO).select(-a, a).to_array();
    let (dens, xs, ys) = (den.to_array(), x.to_array(), y.to_array());
    for k in 0..8 {
        if !(dens[k] > 0.0) {
            out[k] = fast_atan2(ys[k], xs[k]);
        }
    }
    f32x8::from_array(out)
}

/// The frame's usable pixels: depth where it is valid, unmasked and within
/// `[min_depth, max_depth]` (else 0), packed with the colour so that one cache line serves
/// both; computed once, read by every later step.
fn usable_pixels(
    frame: &DepthFrame,
    options: &IntegrationOptions,
    par: &Parallelism,
) -> Vec<Pixel> {
    let w = frame.projection.width() as usize;
    let mut out = vec![Pixel::default(); frame.depth.len()];
    par.for_each_chunk_mut(&mut out, w * ROWS_PER_TASK, |t, chunk| {
        let base = t * w * ROWS_PER_TASK;
        let src = &frame.depth[base..base + chunk.len()];
        let (lo, hi) = (options.min_depth, options.max_depth);
        for (o, &d) in chunk.iter_mut().zip(src) {
            // NaN fails every comparison.
            o.depth = if d > 0.0 && d >= lo && d <= hi && d < f32::INFINITY {
                d
            } else {
                0.0
            };
            o.weight = 1.0;
        }
        if let Some(weight) = frame.weight {
            for (o, &w) in chunk.iter_mut().zip(&weight[base..base + src.len()]) {
                // A pixel without weight is no observation (NaN fails the comparison).
                if w > 0.0 && w.is_finite() {
                    o.weight = w;
                } else {
                    o.depth = 0.0;
                }
            }
        }
        if let Some(mask) = frame.mask {
            for (o, &m) in chunk.iter_mut().zip(&mask[base..base + src.len()]) {
                if !m {
                    o.depth = 0.0;
                }
            }
        }
        if let Some(rgb) = frame.colour {
            let rgb = &rgb[base * 3..(base + src.len()) * 3];
            for (o, c) in chunk.iter_mut().zip(rgb.chunks_exact(3)) {
                o.colour = [c[0], c[1], c[2]];
            }
        }
    });
    out
}

/// The sorted, deduplicated packed keys of the blocks in the truncation band of the usable
/// `pixels` (depth 0 = none), and the number of pixels with a depth.
fn band_keys(
    projection: &Projection,
    pixels: &[Pixel],
    tf: &WorldToCamera,
    rays: &RayTables,
    trunc: f32,
    block_size: f32,
    par: &Parallelism,
) -> (Vec<u64>, usize) {
    let w = projection.width() as usize;
    let h = projection.height() as usize;
    let tasks = h.div_ceil(ROWS_PER_TASK);
    let mut out: Vec<(Vec<u64>, usize)> = vec![(Vec::new(), 0); tasks];
    let inv_block = 1.0 / block_size;
    let origin = Vec3A::from(tf.centre * inv_block);
    let rot = glam::Mat3A::from(tf.camera_to_world) * inv_block;
    par.for_each_chunk_mut(&mut out, 1, |t, slot| {
        let (keys, valid) = &mut slot[0];
        // The last few keys pushed: neighbouring pixels touch the same blocks, so most
        // repeats are caught here instead of being sorted away.
        let mut recent = [u64::MAX; 16];
        let mut next = 0usize;
        // The box of blocks (block units, [lo, hi)) emitted for the last segment: a segment
        // inside it (a convex set) touches only blocks already emitted.
        let mut box_lo = Vec3A::splat(f32::INFINITY);
        let mut box_hi = Vec3A::splat(f32::NEG_INFINITY);
        for r in t * ROWS_PER_TASK..((t + 1) * ROWS_PER_TASK).min(h) {
            for (c, px) in pixels[r * w..(r + 1) * w].iter().enumerate() {
                let d = px.depth;
                if d <= 0.0 {
                    continue;
                }
                *valid += 1;
                let dir = rot * Vec3A::from(rays.ray(c, r));
                let a = origin + dir * (d - trunc).max(0.0);
                let b = origin + dir * (d + trunc);
                let inside = |p: Vec3A| p.cmpge(box_lo).all() && p.cmplt(box_hi).all();
                if inside(a) && inside(b) {
                    continue;
                }
                let (ca, cb) = (floor_i32(Vec3::from(a)), floor_i32(Vec3::from(b)));
                let (lo, hi) = (ca.min(cb), ca.max(cb));
                let mut all_in_range = true;
                for z in lo.z..=hi.z {
                    for y in lo.y..=hi.y {
                        for x in lo.x..=hi.x {
                            let key = BlockKey::new(x, y, z);
                            if !key.in_range() {
                                all_in_range = false;
                                continue;
                            }
                            let k = key.pack();
                            if !recent.contains(&k) {
                                keys.push(k);
                                recent[next] = k;
                                next = (next + 1) % recent.len();
                            }
                        }
                    }
                }
                if all_in_range {
                    box_lo = lo.as_vec3a();
                    box_hi = (hi + glam::IVec3::ONE).as_vec3a();
                } else {
                    box_lo = Vec3A::splat(f32::INFINITY);
                    box_hi = Vec3A::splat(f32::NEG_INFINITY);
                }
            }
        }
        keys.sort_unstable();
        keys.dedup();
    });
    let valid = out.iter().map(|o| o.1).sum();
    let mut keys: Vec<u64> = out.into_iter().flat_map(|o| o.0).collect();
    keys.sort_unstable();
    keys.dedup();
    (keys, valid)
}

/// Tile-wise maximum of the usable depths (0 where a tile has none).
struct DepthTiles {
    cols: usize,
    rows: usize,
    max: Vec<f32>,
}

impl DepthTiles {
    fn new(projection: &Projection, pixels: &[Pixel]) -> Self {
        let w = projection.width() as usize;
        let h = projection.height() as usize;
        let (cols, rows) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let mut max = vec![0.0f32; cols * rows];
        for r in 0..h {
            for c in 0..w {
                let t = &mut max[(r / TILE) * cols + c / TILE];
                *t = t.max(pixels[r * w + c].depth);
            }
        }
        Self { cols, rows, max }
    }

    /// Largest depth in the tiles covering pixel columns `c0..=c1`, rows `r0..=r1`.
    fn max_in(&self, c0: usize, c1: usize, r0: usize, r1: usize) -> f32 {
        let mut m = 0.0f32;
        for tr in r0 / TILE..=(r1 / TILE).min(self.rows - 1) {
            for tc in c0 / TILE..=(c1 / TILE).min(self.cols - 1) {
                m = m.max(self.max[tr * self.cols + tc]);
            }
        }
        m
    }
}

/// Whether some voxel of the block at `key` may lie within the truncation band or in front
/// of a measured surface of the frame (a conservative test: `true` when unsure).
fn block_may_be_seen(
    key: BlockKey,
    projection: &Projection,
    tf: &WorldToCamera,
    tiles: &DepthTiles,
    voxel_size: f32,
    trunc: f32,
) -> bool {
    let w = projection.width() as usize;
    let h = projection.height() as usize;
    let lo = key.origin_voxel().as_vec3() * voxel_size;
    let side = (BLOCK_SIDE - 1) as f32 * voxel_size;
    match projection {
        Projection::Pinhole(_) => {
            let (mut c0, mut c1, mut r0, mut r1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
            let mut min_z = f32::MAX;
            for k in 0..8 {
                let corner = lo
                    + Vec3::new(
                        (k & 1) as f32 * side,
                        ((k >> 1) & 1) as f32 * side,
                        ((k >> 2) & 1) as f32 * side,
                    );
                let p = tf.apply(corner);
                min_z = min_z.min(p.z);
                match projection.project(p) {
                    Some((c, r, _)) => {
                        c0 = c0.min(c);
                        c1 = c1.max(c);
                        r0 = r0.min(r);
                        r1 = r1.max(r);
                    }
                    None => {
                        c0 = f32::MIN;
                        c1 = f32::MAX;
                        r0 = f32::MIN;
                        r1 = f32::MAX;
                    }
                }
            }
            if c1 < -0.5 || r1 < -0.5 || c0 >= w as f32 - 0.5 || r0 >= h as f32 - 0.5 {
                return false;
            }
            let clamp = |v: f32, n: usize| (v + 0.5).clamp(0.0, (n - 1) as f32) as usize;
            let m = tiles.max_in(clamp(c0, w), clamp(c1, w), clamp(r0, h), clamp(r1, h));
            m > 0.0 && min_z <= m + trunc
        }
        Projection::Equirectangular { .. } => {
            let centre = tf.apply(lo + Vec3::splat(side * 0.5));
            let radius = side * 0.5 * 3f32.sqrt();
            let dist = centre.length();
            if dist <= radius * 1.01 {
                return true;
            }
            let alpha = (radius / dist).asin();
            let horizontal = (centre.x * centre.x + centre.z * centre.z).sqrt();
            let lat = (-centre.y).atan2(horizontal);
            let lon = centre.x.atan2(centre.z);
            let (fw, fh) = (w as f32, h as f32);
            let row_of = |l: f32| (-l * std::f32::consts::FRAC_1_PI + 0.5) * fh - 0.5;
            let r0 = (row_of(lat + alpha) - 1.0).clamp(0.0, fh - 1.0) as usize;
            let r1 = (row_of(lat - alpha) + 1.0).clamp(0.0, fh - 1.0) as usize;
            let m = if lat.abs() + alpha >= std::f32::consts::FRAC_PI_2 * 0.999 {
                tiles.max_in(0, w - 1, r0, r1)
            } else {
                let dlon = (alpha.sin() / lat.cos()).min(1.0).asin();
                let col_of = |l: f32| (l * std::f32::consts::FRAC_1_PI * 0.5 + 0.5) * fw - 0.5;
                let a = col_of(lon - dlon) - 1.0;
                let b = col_of(lon + dlon) + 1.0;
                let mut m = 0.0f32;
                // Split at the ±180° seam.
                for (x0, x1) in [(a, b), (a + fw, b + fw), (a - fw, b - fw)] {
                    let (x0, x1) = (x0.max(0.0), x1.min(fw - 1.0));
                    if x0 <= x1 {
                        m = m.max(tiles.max_in(x0 as usize, x1 as usize, r0, r1));
                    }
                }
                m
            };
            m > 0.0 && dist - radius <= m + trunc
        }
    }
}

/// A pixel as the voxel update reads it.
#[derive(Clone, Copy, Debug, Default)]
struct Pixel {
    depth: f32,
    /// The observation's weight (1 unless the frame gives one).
    weight: f32,
    colour: [u8; 3],
}

/// Constants of one frame's voxel update.
struct UpdateContext<'a> {
    projection: Projection,
    /// Per pixel: usable depth (0 = none) and colour, packed so that one cache line serves
    /// both.
    pixels: &'a [Pixel],
    has_colour: bool,
    tf: WorldToCamera,
    weighting: Weighting,
    pixel_offset: f32,
    voxel_size: f32,
    trunc: f32,
    max_weight: f32,
}

/// Folds one observation (signed distance `sdf`, measured depth `d`, pixel `pixel`) into
/// voxel `j`.
#[inline(always)]
fn fuse_voxel(
    ctx: &UpdateContext,
    block: &mut VoxelBlock,
    j: usize,
    sdf: f32,
    d: f32,
    pixel: usize,
) {
    let weight = match ctx.weighting {
        Weighting::Constant => 1.0,
        Weighting::InverseSquareDepth => {
            let base = 1.0 / (d * d);
            if sdf < -ctx.voxel_size {
                base * (ctx.trunc + sdf) / (ctx.trunc - ctx.voxel_size)
            } else {
                base
            }
        }
    };
    let weight = weight * ctx.pixels[pixel].weight;
    if !(weight > 0.0) {
        return;
    }
    let tsdf = sdf.min(ctx.trunc) / ctx.trunc;
    let w0 = block.weight[j];
    let w1 = w0 + weight;
    let inv = 1.0 / w1;
    block.tsdf[j] = (block.tsdf[j] * w0 + tsdf * weight) * inv;
    if ctx.has_colour {
        let c = &mut block.colour[j];
        let src = &ctx.pixels[pixel].colour;
        for k in 0..3 {
            let mixed = (c[k] as f32 * w0 + src[k] as f32 * weight) * inv;
            c[k] = (mixed + 0.5) as u8;
        }
    }
    block.weight[j] = w1.min(ctx.max_weight);
}

impl UpdateContext<'_> {
    /// Updates one block; returns how many voxels changed.
    fn update_block(&self, key: BlockKey, block: &mut VoxelBlock) -> usize {
        match self.projection {
            Projection::Pinhole(k) => self.update_pinhole(key, block, &k),
            Projection::Equirectangular { width, height } => {
                self.update_erp(key, block, width as usize, height as usize)
            }
        }
    }

    /// Camera-frame position of voxel (0, 0, 0) of the block and the steps along x, y, z.
    fn block_frame(&self, key: BlockKey) -> (Vec3, Vec3, Vec3, Vec3) {
        let s = self.voxel_size;
        let o = key.origin_voxel().as_vec3() * s;
        (
            self.tf.apply(o),
            self.tf.rotation.x_axis * s,
            self.tf.rotation.y_axis * s,
            self.tf.rotation.z_axis * s,
        )
    }

    fn update_pinhole(
        &self,
        key: BlockKey,
        block: &mut VoxelBlock,
        k: &PinholeIntrinsics,
    ) -> usize {
        let (p0, ax, ay, az) = self.block_frame(key);
        let (fx, fy) = (k.fx as f32, k.fy as f32);
        // +0.5 (nearest): the truncation of u + 0.5 is the nearest pixel.
        let (cx, cy) = (
            k.cx as f32 + self.pixel_offset,
            k.cy as f32 + self.pixel_offset,
        );
        let (w, fw, fh) = (k.width as usize, k.width as f32, k.height as f32);
        let trunc = self.trunc;
        let mut changed = 0;
        for z in 0..BLOCK_SIDE {
            for y in 0..BLOCK_SIDE {
                let row_base = p0 + ay * y as f32 + az * z as f32;
                for x in 0..BLOCK_SIDE {
                    let p = row_base + ax * x as f32;
                    if !(p.z > 0.0) {
                        continue;
                    }
                    let inv = 1.0 / p.z;
                    let u = fx * p.x * inv + cx;
                    let v = fy * p.y * inv + cy;
                    if !(u >= 0.0 && u < fw && v >= 0.0 && v < fh) {
                        continue;
                    }
                    let pixel = v as usize * w + u as usize;
                    let d = self.pixels[pixel].depth;
                    let sdf = d - p.z;
                    if !(d > 0.0) || sdf < -trunc {
                        continue;
                    }
                    fuse_voxel(self, block, voxel_index(x, y, z), sdf, d, pixel);
                    changed += 1;
                }
            }
        }
        changed
    }

    fn update_erp(&self, key: BlockKey, block: &mut VoxelBlock, w: usize, h: usize) -> usize {
        let (p0, ax, ay, az) = self.block_frame(key);
        let (fw, fh) = (w as f32, h as f32);
        let col_scale = f32x8::splat(std::f32::consts::FRAC_1_PI * 0.5 * fw);
        let row_scale = f32x8::splat(-std::f32::consts::FRAC_1_PI * fh);
        let (col_mid, row_mid) = (f32x8::splat(0.5 * fw), f32x8::splat(0.5 * fh));
        let trunc = self.trunc;
        let xs = f32x8::from_array(std::array::from_fn(|x| x as f32));
        let (step_x, step_y, step_z) = (
            f32x8::splat(ax.x) * xs,
            f32x8::splat(ax.y) * xs,
            f32x8::splat(ax.z) * xs,
        );
        let mut changed = 0;
        for z in 0..BLOCK_SIDE {
            for y in 0..BLOCK_SIDE {
                // One row of the block's voxels at once (BLOCK_SIDE = 8 lanes): the same
                // operations, in the same order, as one voxel at a time.
                let row_base = p0 + ay * y as f32 + az * z as f32;
                let px = f32x8::splat(row_base.x) + step_x;
                let py = f32x8::splat(row_base.y) + step_y;
                let pz = f32x8::splat(row_base.z) + step_z;
                let horizontal2 = px * px + pz * pz;
                let range = (horizontal2 + py * py).sqrt().to_array();
                let lon = fast_atan2_x8(px, pz);
                let lat = fast_atan2_x8(-py, horizontal2.sqrt());
                // Pixel coordinates + 0.5: truncation gives the nearest pixel.
                let col = (lon * col_scale + col_mid).to_array();
                let row = (lat * row_scale + row_mid).to_array();
                for x in 0..BLOCK_SIDE {
                    if !(range[x] > 0.0) {
                        continue;
                    }
                    let c = col[x] as usize;
                    let c = if c >= w { c - w } else { c };
                    let r = (row[x] as usize).min(h - 1);
                    let pixel = r * w + c;
                    let d = self.pixels[pixel].depth;
                    let sdf = d - range[x];
                    if !(d > 0.0) || sdf < -trunc {
                        continue;
                    }
                    fuse_voxel(self, block, voxel_index(x, y, z), sdf, d, pixel);
                    changed += 1;
                }
            }
        }
        changed
    }
}

/// Integrates one frame into `volume` (see the module documentation for the steps).
pub fn integrate(
    volume: &mut TsdfVolume,
    frame: &DepthFrame,
    options: &IntegrationOptions,
    parallelism: &Parallelism,
) -> Result<IntegrationStats, FrameError> {
    frame.validate()?;
    let config = *volume.config();
    let trunc = config.truncation();
    let tf = WorldToCamera::of_pose(&frame.pose);
    let rays = RayTables::new(&frame.projection);
    let pixels = usable_pixels(frame, options, parallelism);
    let (keys, valid_pixels) = band_keys(
        &frame.projection,
        &pixels,
        &tf,
        &rays,
        trunc,
        config.block_size(),
        parallelism,
    );
    let new_blocks = volume.allocate_sorted(&keys);
    let mut selected = vec![false; volume.block_count()];
    for &k in &keys {
        if let Some(i) = volume.find(BlockKey::unpack(k)) {
            selected[i] = true;
        }
    }
    let mut carved_blocks = 0;
    if options.carve_free_space {
        let tiles = DepthTiles::new(&frame.projection, &pixels);
        for (i, key) in volume.keys().iter().enumerate() {
            if !selected[i]
                && block_may_be_seen(
                    *key,
                    &frame.projection,
                    &tf,
                    &tiles,
                    config.voxel_size,
                    trunc,
                )
            {
                selected[i] = true;
                carved_blocks += 1;
            }
        }
    }
    let stamp = volume.begin_change();
    let ctx = UpdateContext {
        projection: frame.projection,
        pixels: &pixels,
        has_colour: frame.colour.is_some(),
        tf,
        weighting: options.weighting,
        pixel_offset: match options.pixel_lookup {
            PixelLookup::Nearest => 0.5,
            PixelLookup::Truncate => 0.0,
        },
        voxel_size: config.voxel_size,
        trunc,
        max_weight: config.max_weight.unwrap_or(f32::INFINITY),
    };
    let (block_keys, blocks, stamps) = volume.parts_mut();
    let mut work: Vec<(BlockKey, &mut VoxelBlock, &mut u64, usize)> = blocks
        .iter_mut()
        .zip(stamps.iter_mut())
        .enumerate()
        .filter(|(i, _)| selected[*i])
        .map(|(i, (b, s))| (block_keys[i], b, s, 0))
        .collect();
    // Blocks in image order (by the pixel their centre projects to), so that neighbouring
    // tasks read neighbouring pixels; the order does not change any result.
    let half = (BLOCK_SIDE as f32 - 1.0) * 0.5 * config.voxel_size;
    work.sort_by_cached_key(|(key, ..)| {
        let centre = ctx
            .tf
            .apply(key.origin_voxel().as_vec3() * config.voxel_size + half);
        match ctx.projection.project(centre) {
            Some((c, r, _)) => ((r.max(0.0) as u64 / 16) << 32) | (c.max(0.0) as u64),
            None => u64::MAX,
        }
    });
    parallelism.for_each_chunk_mut(&mut work, BLOCKS_PER_TASK, |_, chunk| {
        for (key, block, block_stamp, changed) in chunk.iter_mut() {
            *changed = ctx.update_block(*key, block);
            if *changed > 0 {
                **block_stamp = stamp;
            }
        }
    });
    let updated_voxels = work.iter().map(|w| w.3).sum();
    Ok(IntegrationStats {
        valid_pixels,
        new_blocks,
        band_blocks: keys.len(),
        carved_blocks,
        updated_voxels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::TsdfConfig;
    use glam::{DVec3, IVec3};
    use panofleet_engine::camera::CameraPlacement;
    use panofleet_render::{CameraPose, PinholeIntrinsics};

    fn wall_frame(depth: f32) -> (Projection, CameraPose, Vec<f32>) {
        let k = PinholeIntrinsics::from_fov(32, 24, 1.0, 0.78);
        // Looking along +x from the origin at height 1: the wall x = depth.
        let pose = CameraPose::level(&CameraPlacement {
            position: DVec3::new(0.0, 0.0, 1.0),
            yaw: 0.0,
        });
        (Projection::Pinhole(k), pose, vec![depth; 32 * 24])
    }

    #[test]
    fn fast_atan2_x8_is_the_scalar_fast_atan2_bit_for_bit() {
        let specials = [0.0f32, -0.0, 1e-30, -1e-30, 1.0, -1.0, 3.5, -7.25, f32::NAN];
        let mut ys = Vec::new();
        let mut xs = Vec::new();
        for &y in &specials {
            for &x in &specials {
                ys.push(y);
                xs.push(x);
            }
        }
        for i in 0..4000 {
            let a = (i as f32 * 0.618_034).sin() * 5.0;
            let b = (i as f32 * 0.414_213).cos() * 5.0;
            ys.push(a);
            xs.push(b);
        }
        while ys.len() % 8 != 0 {
            ys.push(0.5);
            xs.push(0.25);
        }
        for (yc, xc) in ys.chunks(8).zip(xs.chunks(8)) {
            let got = fast_atan2_x8(
                f32x8::from_array(yc.try_into().unwrap()),
                f32x8::from_array(xc.try_into().unwrap()),
            )
            .to_array();
            for k in 0..8 {
                let want = fast_atan2(yc[k], xc[k]);
                assert!(
                    got[k].to_bits() == want.to_bits() || (got[k].is_nan() && want.is_nan()),
                    "atan2({}, {}): {} vs {}",
                    yc[k],
                    xc[k],
                    got[k],
                    want
                );
            }
        }
    }

    #[test]
    fn fast_atan2_is_within_1e5_of_atan2() {
        let mut worst = 0.0f32;
        for i in 0..2000 {
            let a = (i as f32 / 1000.0 - 1.0) * std::f32::consts::PI;
            for r in [1e-3f32, 0.7, 5.0] {
                let (y, x) = (a.sin() * r, a.cos() * r);
                worst = worst.max((fast_atan2(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 1.2e-5, "{worst}");
        assert_eq!(fast_atan2(0.0, -1.0), std::f32::consts::PI);
        assert_eq!(fast_atan2(1.0, 0.0), std::f32::consts::FRAC_PI_2);
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn a_wall_gives_the_signed_distance_in_the_band() {
        let mut v = TsdfVolume::new(TsdfConfig::with_voxel_size(0.05)).unwrap();
        let (projection, pose, depth) = wall_frame(2.02);
        let frame = DepthFrame {
            projection,
            pose,
            depth: &depth,
            colour: None,
            mask: None,
            weight: None,
        };
        let stats = integrate(
            &mut v,
            &frame,
            &IntegrationOptions::default(),
            &Parallelism::serial(),
        )
        .unwrap();
        assert_eq!(stats.valid_pixels, 32 * 24);
        assert!(stats.new_blocks > 0 && stats.updated_voxels > 0);
        // On the optical axis (y = 0, z = 1 m = voxel 20): voxel x = 40 (2.0 m) is 2 cm in
        // front of the wall, x = 41 (2.05 m) 3 cm behind.
        let t = v.truncation();
        let a = v.voxel(IVec3::new(40, 0, 20)).unwrap();
        assert!((a.tsdf - 0.02 / t).abs() < 1e-4 && a.weight == 1.0, "{a:?}");
        let b = v.voxel(IVec3::new(41, 0, 20)).unwrap();
        assert!((b.tsdf + 0.03 / t).abs() < 1e-4, "{b:?}");
        // Far in front: +1; far behind: untouched.
        assert_eq!(v.voxel(IVec3::new(37, 0, 20)).unwrap().tsdf, 1.0);
        let behind = v.voxel(IVec3::new(44, 0, 20));
        assert!(behind.is_none_or(|x| x.weight == 0.0));
        // No block far from the wall.
        assert!(
            v.keys().iter().all(|k| k.x >= 4 && k.x <= 5),
            "{:?}",
            v.keys()
        );
        // A second frame averages.
        integrate(
            &mut v,
            &frame,
            &IntegrationOptions::default(),
            &Parallelism::serial(),
        )
        .unwrap();
        assert_eq!(v.voxel(IVec3::new(40, 0, 20)).unwrap().weight, 2.0);
    }

    #[test]
    fn masked_and_out_of_range_pixels_are_ignored() {
        let mut v = TsdfVolume::new(TsdfConfig::with_voxel_size(0.05)).unwrap();
        let (projection, pose, depth) = wall_frame(2.0);
        let mask = vec![false; depth.len()];
        let frame = DepthFrame {
            projection,
            pose,
            depth: &depth,
            colour: None,
            mask: Some(&mask),
            weight: None,
        };
        let s = integrate(
            &mut v,
            &frame,
            &IntegrationOptions::default(),
            &Parallelism::serial(),
        )
        .unwrap();
        assert_eq!((s.valid_pixels, v.block_count()), (0, 0));
        let frame = DepthFrame {
            mask: None,
            weight: None,
            ..frame
        };
        let opts = IntegrationOptions {
            max_depth: 1.5,
            ..Default::default()
        };
        integrate(&mut v, &frame, &opts, &Parallelism::serial()).unwrap();
        assert_eq!(v.block_count(), 0);
        let bad = DepthFrame {
            depth: &depth[1..],
            ..frame
        };
        assert!(matches!(
            integrate(&mut v, &bad, &opts, &Parallelism::serial()),
            Err(FrameError::Size { what: "depth", .. })
        ));
    }

    #[test]
    fn erp_carving_clears_a_sphere_seen_once() {
        // An ERP camera at the origin sees a sphere of range 1.5 m, then one of 3 m.
        let mut v = TsdfVolume::new(TsdfConfig::with_voxel_size(0.1)).unwrap();
        let projection = Projection::Equirectangular {
            width: 128,
            height: 64,
        };
        let pose = CameraPose::level(&CameraPlacement {
            position: DVec3::ZERO,
            yaw: 0.0,
        });
        let opts = IntegrationOptions {
            carve_free_space: true,
            ..Default::default()
        };
        let near = vec![1.5f32; 128 * 64];
        let far = vec![3.0f32; 128 * 64];
        for depth in [&near, &far, &far] {
            let frame = DepthFrame {
                projection,
                pose,
                depth,
                colour: None,
                mask: None,
                weight: None,
            };
            integrate(&mut v, &frame, &opts, &Parallelism::with_threads(2)).unwrap();
        }
        // Voxels on the near sphere in several directions (world x forward, z up).
        for p in [
            IVec3::new(15, 0, 0),
            IVec3::new(0, -15, 0),
            IVec3::new(0, 0, 15),
        ] {
            let vox = v.voxel(p).unwrap();
            assert!(vox.tsdf > 0.3 && vox.weight == 3.0, "{p}: {vox:?}");
        }
        // The far sphere is a surface: a voxel at 3 m straddles zero.
        assert!(v.voxel(IVec3::new(-30, 0, 0)).unwrap().tsdf.abs() < 0.01);
    }

    #[test]
    fn carving_clears_an_object_seen_once() {
        let mut v = TsdfVolume::new(TsdfConfig::with_voxel_size(0.05)).unwrap();
        let opts = IntegrationOptions {
            carve_free_space: true,
            ..Default::default()
        };
        // Frame 1 sees an object at 1.5 m; frames 2–4 see the wall at 3 m through that space.
        let (projection, pose, near) = wall_frame(1.5);
        let far = vec![3.0; near.len()];
        let object = IVec3::new(30, 0, 20);
        for (i, depth) in [&near, &far, &far, &far].into_iter().enumerate() {
            let frame = DepthFrame {
                projection,
                pose,
                depth,
                colour: None,
                mask: None,
                weight: None,
            };
            let s = integrate(&mut v, &frame, &opts, &Parallelism::serial()).unwrap();
            if i > 0 {
                assert!(s.carved_blocks > 0);
            }
        }
        let vox = v.voxel(object).unwrap();
        assert!(vox.tsdf > 0.0 && vox.weight == 4.0, "{vox:?}");
        // Without carving the object's voxel keeps its one observation (a ghost surface).
        let mut g = TsdfVolume::new(TsdfConfig::with_voxel_size(0.05)).unwrap();
        for depth in [&near, &far, &far, &far] {
            let frame = DepthFrame {
                projection,
                pose,
                depth,
                colour: None,
                mask: None,
                weight: None,
            };
            integrate(
                &mut g,
                &frame,
                &IntegrationOptions::default(),
                &Parallelism::serial(),
            )
            .unwrap();
        }
        let ghost = g.voxel(object).unwrap();
        assert_eq!((ghost.tsdf, ghost.weight), (0.0, 1.0));
    }
}
