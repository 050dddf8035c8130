//! TSDF fusion benchmark on a room of the thesis's size (scenes/capture-room.ron's geometry:
//! 4.5 m × 7 m, 2.7 m high, table, sofa, shelves, pillar, brick wall), the camera carried round
//! the table in a full circle (thesis §3.4).
//!
//! ```sh
//! cargo run --release -p panofleet-reconstruction --example tsdf_bench -- --out /tmp/tsdf-bench
//! /tmp/o3d-venv/bin/python libs/reconstruction/benches/open3d_tsdf.py /tmp/tsdf-bench
//! cargo run --release -p panofleet-reconstruction --example tsdf_bench -- --out /tmp/tsdf-bench --compare
//! ```
//!
//! The first run renders the frames once into `OUT` in the layout `panofleet capture` writes
//! (`phone/` 640×480 72° pinhole, `theta/views/` four 512² views per ERP, `theta/erp/`
//! 1920×960 ERP, `ground_truth/mesh.ply`), then fuses each sequence at 2 and 5 cm on the
//! given threads (frames preloaded; only integration is timed), meshes, measures memory and
//! the F-score against the ground truth culled to the sequence's views, and writes
//! `ours_<sequence>_<voxel>.ply` and `ours.json`. `--compare` then reads Open3D's meshes
//! (`open3d_<sequence>_<voxel>.ply`, from the script) and prints the F-score between the two
//! at 1 cm and each against the ground truth at 5 cm. `--only phone` fuses one sequence;
//! `--no-eval` skips the evaluation (its F-score column then compares the mesh with itself);
//! `--ignore-labels 6,7` masks robots and the operator; `--truncate-pixels` looks pixels up as
//! Open3D does (⌊u⌋ instead of the nearest pixel) to separate that convention from the rest. `--out` may also name a folder that
//! `panofleet capture scenes/capture-room.ron` wrote (same camera names): it is used as is.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::{DVec3, Vec2};
use image::codecs::jpeg::JpegEncoder;
use image::{ExtendedColorType, ImageBuffer, Luma};
use panofleet_engine::camera::{CameraPlacement, ViewSpec};
use panofleet_engine::components::{Material, Obstacle, ObstacleShape};
use panofleet_engine::grid::Cell;
use panofleet_engine::resources::{Parallelism, WorldConfig};
use panofleet_reconstruction::capture::{ReadOptions, Sequence};
use panofleet_reconstruction::evaluation::{
    EvalOptions, EvalReport, Sampling, VisibilityCuller, evaluate_meshes,
};
use panofleet_reconstruction::ground_truth::{self, SceneSurfaces};
use panofleet_reconstruction::{
    ColouredMesh, Frame, FrameFusion, FrameKey, FusionSettings, IntegrationOptions, MeshOptions,
    PixelLookup, PosedImage, TsdfConfig, TsdfVolume, extract_mesh,
};
use panofleet_render::material::surface_of;
use panofleet_render::{
    CameraPose, PinholeIntrinsics, RenderContext, RenderedImage, SamplingMapCache, SceneGeometry,
    Shader, TextureLibrary, render_erp, render_pinhole,
};

const SEQUENCES: [&str; 3] = ["phone", "theta/views", "theta/erp"];
const VOXELS: [f32; 2] = [0.02, 0.05];

fn capture_room() -> (SceneGeometry, Shader) {
    let rows = 16;
    let cols = 11;
    let world = WorldConfig {
        cell_size: 0.5,
        rows,
        room_height: 2.7,
    };
    let mut obstacles = Vec::new();
    for r in 0..rows as i32 {
        for c in 0..cols as i32 {
            if r == 0 || c == 0 || r == rows as i32 - 1 || c == cols as i32 - 1 {
                obstacles.push(Obstacle {
                    shape: ObstacleShape::Cell(Cell::new(r, c)),
                    height: 2.7,
                    material: Material::Wall,
                });
            }
        }
    }
    let boxes = [
        ((1.75, 2.75), (3.75, 5.25), 0.75, Material::Wood),
        ((0.5, 7.3), (5.0, 7.5), 2.7, Material::Brick),
        ((0.5, 0.5), (1.5, 1.4), 0.8, Material::Fabric),
        ((4.6, 0.5), (5.0, 2.0), 1.9, Material::Metal),
    ];
    for ((x0, y0), (x1, y1), h, m) in boxes {
        obstacles.push(Obstacle {
            shape: ObstacleShape::Box {
                min: Vec2::new(x0, y0),
                max: Vec2::new(x1, y1),
            },
            height: h,
            material: m,
        });
    }
    obstacles.push(Obstacle {
        shape: ObstacleShape::Circle {
            center: Vec2::new(1.0, 6.6),
            radius: 0.2,
        },
        height: 2.7,
        material: Material::Concrete,
    });
    let shader = Shader {
        seed: 11,
        textures: TextureLibrary::default(),
    };
    let boundary = surface_of(&Material::Wall, &shader.textures);
    let g = SceneGeometry::new(&world, cols, obstacles.iter(), boundary, &shader.textures);
    (g, shader)
}

/// Positions round the table (an ellipse), heading along the path.
fn circle(n: usize) -> Vec<CameraPlacement> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let (rx, ry) = (1.35, 2.5);
            let position = DVec3::new(2.75 + rx * a.cos(), 4.0 + ry * a.sin(), 1.2);
            // Direction of motion: d/da (rx cos a, ry sin a).
            let yaw = (ry * a.cos()).atan2(-rx * a.sin());
            CameraPlacement { position, yaw }
        })
        .collect()
}

fn write_frame(dir: &Path, index: usize, img: &RenderedImage, pose: &CameraPose) {
    let stem = format!("{index:08}");
    for d in ["color", "depth", "pose"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    let mut jpg = Vec::new();
    JpegEncoder::new_with_quality(&mut jpg, 95)
        .encode(&img.rgb, img.width, img.height, ExtendedColorType::Rgb8)
        .unwrap();
    std::fs::write(dir.join("color").join(format!("{stem}.jpg")), jpg).unwrap();
    let mm: Vec<u16> = img
        .depth
        .iter()
        .map(|&d| {
            let v = (d * 1000.0).round();
            if v.is_finite() && v > 0.0 && v <= 65535.0 {
                v as u16
            } else {
                0
            }
        })
        .collect();
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_raw(img.width, img.height, mm)
        .unwrap()
        .save(dir.join("depth").join(format!("{stem}.png")))
        .unwrap();
    std::fs::write(dir.join("pose").join(format!("{stem}.txt")), pose.to_text()).unwrap();
}

fn write_intrinsics(dir: &Path, k: &PinholeIntrinsics) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        dir.join("intrinsics.txt"),
        format!(
            "{:.9} 0 {:.9}\n0 {:.9} {:.9}\n0 0 1\n",
            k.fx, k.cx, k.fy, k.cy
        ),
    )
    .unwrap();
}

fn render_all(out: &Path, erp_frames: usize, par: &Parallelism) {
    let (g, shader) = capture_room();
    let ctx = RenderContext {
        geometry: &g,
        shader: &shader,
        parallelism: par,
    };
    let gt = SceneSurfaces::of_scene(&g);
    std::fs::create_dir_all(out.join("ground_truth")).unwrap();
    let bytes = gt
        .mesh(&shader)
        .to_ply_bytes_with(&ground_truth::mesh_comments());
    std::fs::write(out.join("ground_truth/mesh.ply"), bytes).unwrap();
    let views = ViewSpec::four(512, 90f32.to_radians());
    let plan = SamplingMapCache::default().plan(1920, 960, &views);
    let phone = PinholeIntrinsics::from_fov(640, 480, 72f64.to_radians(), {
        let fx = 639.0 / (2.0 * 36f64.to_radians().tan());
        2.0 * (479.0 / (2.0 * fx)).atan()
    });
    write_intrinsics(&out.join("theta/views"), &plan.intrinsics(0));
    for (i, p) in circle(erp_frames).iter().enumerate() {
        let pose = CameraPose::level(p);
        let erp = render_erp(&ctx, p, 1920, 960);
        write_frame(&out.join("theta/erp"), i, &erp, &pose);
        for (j, (v, img)) in views.iter().zip(plan.sample(&erp, par)).enumerate() {
            write_frame(&out.join("theta/views"), i * 4 + j, &img, &pose.view(v));
        }
        // The phone: one frame inwards (towards the table), one outwards.
        for (j, turn) in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2]
            .iter()
            .enumerate()
        {
            let place = CameraPlacement {
                yaw: p.yaw + turn,
                ..*p
            };
            let img = render_pinhole(&ctx, &place, &phone);
            write_frame(
                &out.join("phone"),
                i * 2 + j,
                &img,
                &CameraPose::level(&place),
            );
        }
    }
    write_intrinsics(&out.join("phone"), &phone);
}

fn ms(v: &[f64]) -> (f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    (
        s[s.len() / 2] * 1e3,
        s.iter().sum::<f64>() / s.len() as f64 * 1e3,
    )
}

fn slug(seq: &str) -> String {
    seq.replace('/', "_")
}

fn fuse_all(
    out: &Path,
    par: &Parallelism,
    only: Option<&str>,
    with_eval: bool,
    ignore: &[u8],
    integration: IntegrationOptions,
) -> serde_json::Value {
    let gt = ColouredMesh::read_ply(&out.join("ground_truth/mesh.ply")).unwrap();
    let eval = EvalOptions::default();
    let mut rows = Vec::new();
    println!(
        "| sequence | frames | voxel | integrate median / mean (ms per frame) | mesh (ms) | blocks | memory (MB) | B per m² | F@5cm vs GT (culled) | acc / comp (cm) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for seq_name in SEQUENCES
        .into_iter()
        .filter(|s| only.is_none_or(|o| o == *s))
    {
        let seq = Sequence::open(&out.join(seq_name), ReadOptions::default()).unwrap();
        let frames: Vec<Frame> = (0..seq.len()).map(|i| seq.read_frame(i).unwrap()).collect();
        let masks: Vec<Option<Vec<bool>>> = frames.iter().map(|f| f.label_mask(ignore)).collect();
        let mut culler = VisibilityCuller::for_mesh(&gt, &eval);
        if with_eval {
            for (f, mask) in frames.iter().zip(&masks) {
                culler.observe(&f.view(mask.as_deref()), par);
            }
        }
        for voxel in VOXELS {
            let mut v = TsdfVolume::new(TsdfConfig::with_voxel_size(voxel)).unwrap();
            let mut times = Vec::new();
            let mut fusion = FrameFusion::new(FusionSettings {
                integration,
                ignore_labels: ignore.to_vec(),
                ..FusionSettings::default()
            })
            .expect("the default depth source needs no settings");
            for (i, f) in frames.iter().enumerate() {
                let key = FrameKey {
                    stream: 0,
                    image: i as u64,
                };
                let fused = fusion
                    .fuse(&mut v, &PosedImage::of_frame(f), key, par)
                    .unwrap();
                times.push(fused.integrate_seconds);
            }
            let t = Instant::now();
            let mesh = extract_mesh(&v, &MeshOptions::default(), par);
            let mesh_ms = t.elapsed().as_secs_f64() * 1e3;
            mesh.write_ply(&out.join(format!("ours_{}_{voxel}.ply", slug(seq_name))))
                .unwrap();
            let mem = v.memory();
            let r = if with_eval {
                evaluate_meshes(&mesh, &gt, Some(&culler), &eval, par).unwrap()
            } else {
                evaluate_meshes(&mesh, &mesh, None, &eval, par).unwrap()
            };
            let (med, mean) = ms(&times);
            println!(
                "| {seq_name} | {} | {:.0} cm | {med:.2} / {mean:.2} | {mesh_ms:.0} | {} | {:.1} | {:.0} k | {:.4} | {:.2} / {:.2} |",
                frames.len(),
                voxel * 100.0,
                mem.blocks,
                mem.megabytes(),
                mem.bytes_per_square_metre(mesh.area()).unwrap_or(0.0) / 1e3,
                r.fscore,
                r.accuracy * 100.0,
                r.completeness * 100.0
            );
            rows.push(serde_json::json!({
                "sequence": seq_name, "frames": frames.len(), "voxel": voxel,
                "integrate_ms_median": med, "integrate_ms_mean": mean, "mesh_ms": mesh_ms,
                "blocks": mem.blocks, "memory_mb": mem.megabytes(),
                "triangles": mesh.triangles.len(), "area_m2": mesh.area(),
                "visible_gt_fraction": culler.visible_fraction(), "eval": r,
            }));
        }
    }
    serde_json::json!({ "threads": par.threads(), "rows": rows })
}

fn compare(out: &Path, par: &Parallelism) {
    let gt = ColouredMesh::read_ply(&out.join("ground_truth/mesh.ply")).unwrap();
    let dense = EvalOptions {
        threshold: 0.01,
        sampling: Sampling::Uniform { density: 40_000.0 },
        downsample: None,
        seed: 0,
    };
    let eval = EvalOptions::default();
    println!(
        "| sequence | voxel | F@1cm ours vs Open3D | acc / comp ours→O3D (mm) | F@5cm ours vs GT | F@5cm Open3D vs GT | triangles ours / Open3D |"
    );
    println!("|---|---|---|---|---|---|---|");
    for seq_name in SEQUENCES {
        let seq = Sequence::open(&out.join(seq_name), ReadOptions::default()).unwrap();
        let mut culler = VisibilityCuller::for_mesh(&gt, &eval);
        for i in 0..seq.len() {
            let f = seq.read_frame(i).unwrap();
            culler.observe(&f.view(None), par);
        }
        for voxel in VOXELS {
            let theirs_path = out.join(format!("open3d_{}_{voxel}.ply", slug(seq_name)));
            if !theirs_path.is_file() {
                continue;
            }
            let ours =
                ColouredMesh::read_ply(&out.join(format!("ours_{}_{voxel}.ply", slug(seq_name))))
                    .unwrap();
            let theirs = ColouredMesh::read_ply(&theirs_path).unwrap();
            let pair: EvalReport = evaluate_meshes(&ours, &theirs, None, &dense, par).unwrap();
            let a = evaluate_meshes(&ours, &gt, Some(&culler), &eval, par).unwrap();
            let b = evaluate_meshes(&theirs, &gt, Some(&culler), &eval, par).unwrap();
            println!(
                "| {seq_name} | {:.0} cm | {:.4} | {:.2} / {:.2} | {:.4} | {:.4} | {} / {} |",
                voxel * 100.0,
                pair.fscore,
                pair.accuracy * 1e3,
                pair.completeness * 1e3,
                a.fscore,
                b.fscore,
                ours.triangles.len(),
                theirs.triangles.len()
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let out = PathBuf::from(arg("--out").unwrap_or_else(|| "tsdf-bench".into()));
    let threads: usize = arg("--threads").and_then(|t| t.parse().ok()).unwrap_or(2);
    let erp_frames: usize = arg("--erp-frames")
        .and_then(|t| t.parse().ok())
        .unwrap_or(24);
    let par = Parallelism::with_threads(threads);
    if args.iter().any(|a| a == "--compare") {
        compare(&out, &par);
        return;
    }
    if !out.join("ground_truth/mesh.ply").is_file() {
        let t = Instant::now();
        render_all(&out, erp_frames, &par);
        eprintln!(
            "rendered {erp_frames} positions in {:.1} s",
            t.elapsed().as_secs_f64()
        );
    }
    let only = arg("--only");
    let ignore: Vec<u8> = arg("--ignore-labels")
        .map(|l| l.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_default();
    let report = fuse_all(
        &out,
        &par,
        only.as_deref(),
        !args.iter().any(|a| a == "--no-eval"),
        &ignore,
        IntegrationOptions {
            pixel_lookup: if args.iter().any(|a| a == "--truncate-pixels") {
                PixelLookup::Truncate
            } else {
                PixelLookup::Nearest
            },
            ..IntegrationOptions::default()
        },
    );
    std::fs::write(
        out.join("ours.json"),
        serde_json::to_string_pretty(&report).unwrap(),
    )
    .unwrap();
}
