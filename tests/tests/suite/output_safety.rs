//! No command destroys its inputs or a file it did not write, and none reports a meaningless
//! number as a result: outputs that are inputs (or inside an input folder) are refused, an
//! existing file panofleet did not write needs `--force`, and an empty or degenerate mesh, a
//! map with no surface or absurd settings give a clear error. Every refused call leaves its
//! inputs byte-identical.

use std::path::{Path, PathBuf};

use panofleet::prelude::*;
use panofleet_cli::run_with_args_to;

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("panofleet-outputs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Runs the command line; the error's message.
fn cli(args: &[&str]) -> Result<(), String> {
    let mut all = vec!["panofleet"];
    all.extend_from_slice(args);
    run_with_args_to(all, &mut std::io::sink()).map_err(|e| e.to_string())
}

const SCENE: &str = r#"Scene(
    seed: 1,
    map: Ascii(["......", "......", "......", "......", "......"]),
    agents: Explicit([(start: (0, 0), goal: (4, 5))]),
    fov: 3,
    policy: Greedy(),
    max_steps: 8,
)"#;

/// A pinhole sequence folder of two frames whose depth is `depth_mm` everywhere.
fn sequence(dir: &Path, depth_mm: u16) -> PathBuf {
    let seq = dir.join("seq");
    for sub in ["depth", "pose"] {
        std::fs::create_dir_all(seq.join(sub)).unwrap();
    }
    std::fs::write(seq.join("intrinsics.txt"), "8 0 7.5\n0 8 5.5\n0 0 1\n").unwrap();
    for k in 0..2 {
        let img =
            image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(16, 12, image::Luma([depth_mm]));
        img.save(seq.join(format!("depth/{k:08}.png"))).unwrap();
        std::fs::write(
            seq.join(format!("pose/{k:08}.txt")),
            format!("1 0 0 {}\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", k as f32 * 0.05),
        )
        .unwrap();
    }
    seq
}

fn ply(path: &Path, body: &str, vertices: usize, faces: usize) {
    std::fs::write(
        path,
        format!(
            "ply\nformat ascii 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n\
             property float z\nelement face {faces}\nproperty list uchar int vertex_indices\n\
             end_header\n{body}"
        ),
    )
    .unwrap();
}

#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let dir = out_dir("inputs");
    let scene = dir.join("scene.ron");
    std::fs::write(&scene, SCENE).unwrap();
    let seq = sequence(&dir, 1500);
    let depth = seq.join("depth/00000000.png");
    let depth_bytes = std::fs::read(&depth).unwrap();
    // fuse onto one of its own depth images, or anywhere inside the folder it reads.
    let e = cli(&["fuse", &s(&seq), "--out", &s(&depth), "--quiet"]).unwrap_err();
    assert!(e.contains("inside the command's capture folder"), "{e}");
    let e = cli(&[
        "fuse",
        &s(&seq),
        "--out",
        &s(&seq.join("mesh.ply")),
        "--quiet",
        "--force",
    ])
    .unwrap_err();
    assert!(e.contains("inside the command's capture folder"), "{e}");
    assert_eq!(std::fs::read(&depth).unwrap(), depth_bytes);
    // run --record / --render onto the scene (also by another spelling of its path).
    for flag in ["--record", "--render"] {
        let e = cli(&["run", &s(&scene), flag, &s(&scene)]).unwrap_err();
        assert!(e.contains("also the command's scene"), "{flag}: {e}");
    }
    let other_spelling = dir.join("seq/../scene.ron");
    let e = cli(&[
        "run",
        &s(&scene),
        "--record",
        &s(&other_spelling),
        "--force",
    ])
    .unwrap_err();
    assert!(e.contains("also the command's scene"), "{e}");
    assert_eq!(std::fs::read_to_string(&scene).unwrap(), SCENE);
    // eval --json onto either mesh.
    let pred = dir.join("pred.ply");
    ply(&pred, "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 3, 1);
    let pred_bytes = std::fs::read(&pred).unwrap();
    let e = cli(&["eval", &s(&pred), &s(&pred), "--json", &s(&pred)]).unwrap_err();
    assert!(e.contains("also the command's predicted mesh"), "{e}");
    assert_eq!(std::fs::read(&pred).unwrap(), pred_bytes);
    // An output folder that is one of the inputs.
    let shard = dir.join("shard");
    std::fs::create_dir_all(&shard).unwrap();
    let e = cli(&["merge", "--out", &s(&shard), &s(&shard)]).unwrap_err();
    assert!(
        e.contains("also the command's bench folder to merge"),
        "{e}"
    );
    // bench into the map file it reads (the check is the runner's, so the Python package's
    // bench has it too).
    let map = dir.join("room.map");
    std::fs::write(
        &map,
        "type octile\nheight 4\nwidth 4\nmap\n....\n....\n....\n....\n",
    )
    .unwrap();
    let e = cli(&[
        "bench",
        "--suite",
        "movingai",
        "--map",
        &s(&map),
        "--out",
        &s(&map),
        "--quiet",
    ])
    .unwrap_err();
    assert!(e.contains("also the command's map"), "{e}");
    assert!(
        std::fs::read_to_string(&map)
            .unwrap()
            .starts_with("type octile")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_file_panofleet_did_not_write_is_replaced_only_with_force() {
    let dir = out_dir("force");
    let scene = dir.join("scene.ron");
    std::fs::write(&scene, SCENE).unwrap();
    let notes = dir.join("notes.jsonl");
    std::fs::write(&notes, "my own notes\n").unwrap();
    let e = cli(&["run", &s(&scene), "--record", &s(&notes)]).unwrap_err();
    assert!(
        e.contains("not written by panofleet") && e.contains("--force"),
        "{e}"
    );
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "my own notes\n");
    cli(&["run", &s(&scene), "--record", &s(&notes), "--force"]).unwrap();
    // What panofleet wrote, it may write again: a trajectory, a PNG, a GIF, a mesh, a report.
    cli(&["run", &s(&scene), "--record", &s(&notes)]).unwrap();
    for picture in ["end.png", "run.gif"] {
        let p = dir.join(picture);
        cli(&["run", &s(&scene), "--render", &s(&p)]).unwrap();
        cli(&["run", &s(&scene), "--render", &s(&p)]).unwrap();
        let img = image::open(&p).unwrap();
        assert!(img.width() > 0);
    }
    let seq = sequence(&dir, 1500);
    let mesh = dir.join("mesh.ply");
    for _ in 0..2 {
        cli(&[
            "fuse",
            &s(&seq),
            "--out",
            &s(&mesh),
            "--voxel",
            "0.05",
            "--quiet",
        ])
        .unwrap();
    }
    let json = dir.join("eval.json");
    for _ in 0..2 {
        cli(&["eval", &s(&mesh), &s(&mesh), "--json", &s(&json)]).unwrap();
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["format"], "panofleet eval v1");
    assert!(report["fscore"].as_f64().unwrap() > 0.99);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn meshes_with_no_surface_or_broken_geometry_give_no_number() {
    let dir = out_dir("eval");
    let gt = dir.join("gt.ply");
    ply(&gt, "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 3, 1);
    let cases = [
        (
            "no faces",
            "0 0 0\n1 0 0\n0 1 0\n",
            3,
            0,
            "no surface to evaluate",
        ),
        (
            "degenerate faces",
            "0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n",
            3,
            1,
            "none with an area",
        ),
        (
            "a NaN vertex",
            "0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n",
            3,
            1,
            "finite",
        ),
        (
            "more vertices than declared",
            "0 0 0\n1 0 0\n0 1 0\n5 5 5\n3 0 1 2\n",
            3,
            1,
            "more data than its header declares",
        ),
        (
            "a huge vertex count",
            "0 0 0\n",
            1_000_000_000_000,
            1,
            "more data than the file holds",
        ),
    ];
    for (what, body, v, f, want) in cases {
        let pred = dir.join("pred.ply");
        ply(&pred, body, v, f);
        let e = cli(&["eval", &s(&pred), &s(&gt)]).unwrap_err();
        assert!(e.contains(want), "{what}: {e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_fusion_that_yields_no_surface_or_absurd_settings_is_an_error() {
    let dir = out_dir("fuse");
    let out = dir.join("m.ply");
    for (depth, what) in [(0u16, "all-zero depth"), (60_000, "depth beyond the range")] {
        let seq = sequence(&dir.join(format!("d{depth}")), depth);
        let e = cli(&["fuse", &s(&seq), "--out", &s(&out), "--quiet"]).unwrap_err();
        assert!(e.contains("has no surface"), "{what}: {e}");
        assert!(!out.exists(), "{what}: nothing is written");
    }
    let seq = sequence(&dir, 1500);
    for (flag, value) in [
        ("--voxel", "1e9"),
        ("--voxel", "1e-9"),
        ("--voxel", "0"),
        ("--truncation", "1000"),
        ("--truncation", "1e9"),
    ] {
        let e = cli(&["fuse", &s(&seq), "--out", &s(&out), flag, value, "--quiet"]).unwrap_err();
        assert!(
            e.contains("--voxel / --truncation") && e.contains("between"),
            "{flag} {value}: {e}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn absurd_pose_drift_and_depth_ranges_are_refused_at_build() {
    let scene = |mapping: &str| {
        Scene::from_ron(
            &format!(
                r#"Scene(
    map: Ascii(["......", "......", "......", "......", "......"]),
    agents: Explicit([(start: (0, 0), goal: (4, 5))]),
    fov: 3,
    policy: Greedy(),
    cameras: [(mount: Agent(0), every: Ticks(1), kind: Erp(width: 32, height: 16, views: None))],
    mapping: {mapping},
)"#
            ),
            None,
        )
        .unwrap()
    };
    let build = |mapping: &str| {
        panofleet::testkit::build(scene(mapping), 1)
            .map(drop)
            .unwrap_err()
            .to_string()
    };
    let e = build("(poses: Drift(yaw_deg_per_sqrt_m: 1e30, position_m_per_sqrt_m: 1e30))");
    assert!(e.contains("yaw_deg_per_sqrt_m") && e.contains("30"), "{e}");
    let e = build("(poses: Drift(yaw_deg_per_sqrt_m: 1, position_m_per_sqrt_m: 5))");
    assert!(e.contains("position_m_per_sqrt_m"), "{e}");
    let e = build("(max_depth: 0.01)");
    assert!(e.contains("mapping.max_depth") && e.contains("0.2"), "{e}");
    // A usable drift builds.
    panofleet::testkit::build(
        scene("(poses: Drift(yaw_deg_per_sqrt_m: 1, position_m_per_sqrt_m: 0.01))"),
        1,
    )
    .unwrap();
}

#[test]
fn reconstruct_names_its_flag_and_offers_no_flag_it_lacks() {
    let dir = out_dir("reconstruct");
    let scene = dir.join("scene.ron");
    std::fs::write(
        &scene,
        SCENE.replace(
            "max_steps: 8,",
            "max_steps: 2,\n    cameras: [(mount: Agent(0), every: Ticks(1), kind: Erp(width: 32, height: 16, views: None))],",
        ),
    )
    .unwrap();
    let e = cli(&[
        "reconstruct",
        &s(&scene),
        "--out",
        &s(&dir.join("o")),
        "--voxel",
        "0",
    ])
    .unwrap_err();
    assert!(
        e.starts_with("--voxel 0:") && !e.contains("scene.ron"),
        "{e}"
    );
    let full = dir.join("full");
    std::fs::create_dir_all(&full).unwrap();
    std::fs::write(full.join("x.txt"), "x").unwrap();
    let e = cli(&["reconstruct", &s(&scene), "--out", &s(&full), "--quiet"]).unwrap_err();
    assert!(e.contains("not empty"), "{e}");
    assert!(!e.contains("--resume"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
