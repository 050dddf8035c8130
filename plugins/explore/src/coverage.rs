//! Surface coverage, the evaluation of an exploration (it never steers the fleet): points
//! sampled on the building's ground-truth surface, kept where a camera at the fleet's height
//! on some free cell could see them (the visible surface), and the share of those within 5 cm
//! of the fleet's map — a point is covered when the voxel nearest to it was observed and the
//! map's surface passes within the distance there.

use glam::{DVec2, IVec3, Vec3};
use panofleet_capture::CaptureRig;
use panofleet_engine::camera::CameraPlacement;
use panofleet_engine::prelude::*;
use panofleet_reconstruction::evaluation::sample_surface;
use panofleet_reconstruction::{DepthFrame, Projection, TsdfVolume, VisibilityCuller};
use panofleet_render::{CameraPose, RenderContext, render_erp};

/// The visible ground-truth surface and how to measure its coverage.
#[derive(Clone, Debug)]
pub struct CoverageTarget {
    /// Points on the visible surface, metres.
    pub points: Vec<Vec3>,
    /// Share of the sampled surface that is visible from some free cell.
    pub visible_share: f64,
    /// A point is covered within this distance of the map's surface, metres.
    pub distance: f32,
}

/// How the visible surface is found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoverageSettings {
    /// Points per square metre of surface.
    pub density: f64,
    /// Viewpoints on every `stride`-th free cell (rows and columns).
    pub stride: u32,
    /// Camera height of the viewpoints, metres.
    pub camera_height: f64,
    /// Size of the viewpoints' ERP renders, pixels (width; height is half).
    pub erp_width: u32,
    /// Coverage distance, metres.
    pub distance: f32,
}

impl Default for CoverageSettings {
    fn default() -> Self {
        Self {
            density: 100.0,
            stride: 2,
            camera_height: 1.0,
            erp_width: 256,
            distance: 0.05,
        }
    }
}

impl CoverageTarget {
    /// The visible surface of the scene in `rig` over the free cells of `grid`, as seen from
    /// the cells of `viewpoints` (typically every `stride`-th free cell reachable from the
    /// fleet's start).
    pub fn new(
        rig: &mut CaptureRig,
        world: &WorldConfig,
        viewpoints: &[Cell],
        settings: &CoverageSettings,
        seed: u64,
        parallelism: &Parallelism,
    ) -> Self {
        let mesh = panofleet_mapping::ground_truth_mesh(rig);
        let points = sample_surface(&mesh, settings.density, seed);
        let mut culler = VisibilityCuller::new(points);
        rig.geometry.set_dynamic(Vec::new());
        let ctx = RenderContext {
            geometry: &rig.geometry,
            shader: &rig.shader,
            parallelism,
        };
        let (w, h) = (settings.erp_width.max(8), (settings.erp_width / 2).max(4));
        for cell in viewpoints {
            let c = world.cell_center(*cell);
            let placement = CameraPlacement {
                position: DVec2::new(c.x as f64, c.y as f64).extend(settings.camera_height),
                yaw: 0.0,
            };
            let image = render_erp(&ctx, &placement, w, h);
            culler.observe(
                &DepthFrame {
                    projection: Projection::Equirectangular {
                        width: w,
                        height: h,
                    },
                    pose: CameraPose::level(&placement),
                    depth: &image.depth,
                    colour: None,
                    mask: None,
                    weight: None,
                },
                parallelism,
            );
        }
        let visible_share = culler.visible_fraction();
        let points = culler.visible_points();
        Self {
            points,
            visible_share,
            distance: settings.distance,
        }
    }

    /// The share of the visible surface `map` covers (0 for an empty target): a point is
    /// covered when its nearest voxel was observed with the surface within the distance, or
    /// when the map's surface passes through the voxel cell around it (its eight corner voxels
    /// observed, of both signs — the cell marching cubes draws a surface in). The second rule
    /// matters at grazing angles, where a projective TSDF overstates the distance to the
    /// surface although the zero crossing, and so the mesh, is in place.
    pub fn coverage(&self, map: &TsdfVolume) -> f64 {
        if self.points.is_empty() {
            return 0.0;
        }
        let v = map.voxel_size();
        let trunc = map.truncation();
        let covered = self
            .points
            .iter()
            .filter(|p| {
                let nearest = (**p / v).round().as_ivec3();
                if map
                    .voxel(nearest)
                    .is_some_and(|x| x.weight > 0.0 && (x.tsdf * trunc).abs() <= self.distance)
                {
                    return true;
                }
                let base = (**p / v).floor().as_ivec3();
                let (mut positive, mut negative) = (false, false);
                for corner in 0..8 {
                    let idx = base + IVec3::new(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
                    match map.voxel(idx) {
                        Some(x) if x.weight > 0.0 => {
                            if x.tsdf >= 0.0 {
                                positive = true;
                            } else {
                                negative = true;
                            }
                        }
                        _ => return false,
                    }
                }
                positive && negative
            })
            .count();
        covered as f64 / self.points.len() as f64
    }
}
