//! End-to-end `panofleet reconstruct`, `fuse` and `eval` (in-process): the files they write,
//! the metrics in them, and clear errors for bad input.

use std::path::{Path, PathBuf};

use panofleet_cli::run_with_args;
use panofleet_tests::repo_root;

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("panofleet-mapping-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The capture-room scene at test resolutions, 8 ticks.
fn small_scene(dir: &Path, mapping: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo_root().join("scenes/capture-room.ron")).unwrap();
    let text = text
        .replace(
            "width: 1920, height: 960, views: Four, view_size: 512",
            "width: 192, height: 96, views: Four, view_size: 48",
        )
        .replace(
            "width: 1920, height: 960, views: None",
            "width: 128, height: 64, views: None",
        )
        .replace("width: 640, height: 480", "width: 64, height: 48")
        .replace(
            "max_steps: 64",
            &if mapping.is_empty() {
                "max_steps: 8".to_string()
            } else {
                format!("max_steps: 8,\n    mapping: {mapping}")
            },
        );
    assert!(text.contains("view_size: 48") && text.contains("max_steps: 8"));
    let p = dir.join("scene.ron");
    std::fs::write(&p, text).unwrap();
    p
}

fn cli(args: &[&str]) -> Result<(), panofleet_cli::CliError> {
    run_with_args(std::iter::once("panofleet").chain(args.iter().copied()))
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap()
}

#[test]
fn reconstruct_writes_the_mesh_the_ground_truth_the_metrics_and_a_picture() {
    let dir = out_dir("reconstruct");
    let scene = small_scene(&dir, "(voxel: 0.05)");
    let out = dir.join("out");
    let s = |p: &Path| p.display().to_string();
    cli(&["reconstruct", &s(&scene), "--out", &s(&out), "--quiet"]).unwrap();
    for f in [
        "mesh.ply",
        "ground_truth.ply",
        "eval.json",
        "eval.md",
        "map-fleet.png",
        "reconstruct.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let eval = read_json(&out.join("eval.json"));
    let map = &eval["maps"][0];
    assert_eq!(map["owner"], "Fleet");
    // Three cameras (two 360°) see most of the room in 8 ticks; what they fused is right.
    assert!(map["eval"]["precision"].as_f64().unwrap() > 0.9, "{eval}");
    assert!(map["eval"]["fscore"].as_f64().unwrap() > 0.5, "{eval}");
    assert!(eval["visible_fraction"].as_f64().unwrap() > 0.3, "{eval}");
    assert!(eval["stats"]["images"].as_u64().unwrap() > 0);
    let mesh = panofleet::reconstruction::ColouredMesh::read_ply(&out.join("mesh.ply")).unwrap();
    assert_eq!(mesh.len() as u64, map["triangles"].as_u64().unwrap());
    // The folder now holds a reconstruction: a second run is refused, nothing overwritten.
    let e = cli(&["reconstruct", &s(&scene), "--out", &s(&out), "--quiet"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("not empty"), "{e}");
    // Overrides are checked like the scene's values.
    let e = cli(&[
        "reconstruct",
        &s(&scene),
        "--out",
        &s(&dir.join("o2")),
        "--voxel",
        "7",
        "--quiet",
    ])
    .unwrap_err()
    .to_string();
    // The flag's value is the flag's error, not the scene file's.
    assert!(
        e.contains("--voxel 7") && !e.contains("mapping.voxel"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_capture_folder_fuses_into_a_mesh_that_eval_compares_with_the_ground_truth() {
    let dir = out_dir("fuse");
    let scene = small_scene(&dir, "");
    let cap = dir.join("capture");
    let s = |p: &Path| p.display().to_string();
    cli(&[
        "capture",
        &s(&scene),
        "--out",
        &s(&cap),
        "--quiet",
        "--gt-density",
        "100",
    ])
    .unwrap();
    let mesh = dir.join("mesh.ply");
    cli(&[
        "fuse",
        &s(&cap.join("theta/erp")),
        "--out",
        &s(&mesh),
        "--voxel",
        "0.05",
        "--ignore-labels",
        "robot,operator",
        "--quiet",
    ])
    .unwrap();
    let json = dir.join("eval.json");
    cli(&[
        "eval",
        &s(&mesh),
        &s(&cap.join("ground_truth/mesh.ply")),
        "--json",
        &s(&json),
    ])
    .unwrap();
    let e = read_json(&json);
    assert!(e["precision"].as_f64().unwrap() > 0.9, "{e}");
    assert!(e["fscore"].as_f64().unwrap() > 0.3, "{e}");
    // A whole capture root fuses every sequence into one volume.
    let all = dir.join("all.ply");
    cli(&[
        "fuse",
        &s(&cap),
        "--out",
        &s(&all),
        "--voxel",
        "0.05",
        "--quiet",
    ])
    .unwrap();
    assert!(all.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn fuse_and_eval_name_the_bad_file_or_argument() {
    let dir = out_dir("errors");
    // Outputs go outside the folder fuse reads.
    let outs = out_dir("errors-out");
    let s = |p: &Path| p.display().to_string();
    let e = cli(&[
        "fuse",
        &s(&dir.join("nowhere")),
        "--out",
        &s(&outs.join("m.ply")),
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("nowhere"), "{e}");
    let e = cli(&[
        "fuse",
        &s(&dir),
        "--out",
        &s(&outs.join("m.ply")),
        "--ignore-labels",
        "ghost",
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("ghost") && e.contains("operator"), "{e}");
    std::fs::write(
        dir.join("bad.ply"),
        "ply\nformat ascii 1.0\nelement vertex 2\nend_header\n1 2\n",
    )
    .unwrap();
    let e = cli(&["eval", &s(&dir.join("bad.ply")), &s(&dir.join("bad.ply"))])
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.ply"), "{e}");
    let e = cli(&["eval", &s(&dir.join("none.ply")), &s(&dir.join("bad.ply"))])
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.ply"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn depth_from_colour_through_the_cli_is_scored_fused_and_checked() {
    let dir = out_dir("stereo");
    let scene = small_scene(&dir, "");
    let cap = dir.join("capture");
    let s = |p: &Path| p.display().to_string();
    cli(&["capture", &s(&scene), "--out", &s(&cap), "--quiet"]).unwrap();
    let erp = cap.join("theta/erp");
    let settings = "(downsample: 1, baseline: 0.5, consistent_partners: 1)";
    let json = dir.join("depth.json");
    let depths = dir.join("depths");
    cli(&[
        "eval-depth",
        &s(&erp),
        "--stereo",
        settings,
        "--json",
        &s(&json),
        "--depth-out",
        &s(&depths),
        "--quiet",
    ])
    .unwrap();
    let e = read_json(&json);
    eprintln!("{e}");
    let all = &e["overall"];
    assert!(all["completeness"].as_f64().unwrap() > 0.1, "{e}");
    assert!(all["abs_rel"].as_f64().unwrap() < 0.1, "{e}");
    assert!(e["by_label"]["wall"]["pixels"].as_u64().unwrap() > 0, "{e}");
    let frames = std::fs::read_dir(erp.join("color")).unwrap().count();
    assert_eq!(std::fs::read_dir(&depths).unwrap().count(), frames);
    let mesh = dir.join("rgb.ply");
    cli(&[
        "fuse",
        &s(&erp),
        "--depth",
        "stereo",
        "--stereo",
        settings,
        "--min-weight",
        "1",
        "--voxel",
        "0.05",
        "--out",
        &s(&mesh),
        "--quiet",
    ])
    .unwrap();
    let eval = dir.join("eval.json");
    cli(&[
        "eval",
        &s(&mesh),
        &s(&cap.join("ground_truth/mesh.ply")),
        "--json",
        &s(&eval),
    ])
    .unwrap();
    let r = read_json(&eval);
    eprintln!("{r}");
    assert!(r["precision"].as_f64().unwrap() > 0.3, "{r}");
    // Bad settings name the field; stereo settings need stereo depth.
    let bad = |args: &[&str]| cli(args).unwrap_err().to_string();
    let out = s(&dir.join("x.ply"));
    let e = bad(&[
        "fuse",
        &s(&erp),
        "--depth",
        "stereo",
        "--stereo",
        "(hypotheses: 1)",
        "--out",
        &out,
    ]);
    assert!(e.contains("hypotheses") && e.contains("3 to 1024"), "{e}");
    let e = bad(&[
        "fuse",
        &s(&erp),
        "--stereo",
        "(downsample: 2)",
        "--out",
        &out,
    ]);
    assert!(e.contains("--depth stereo"), "{e}");
    // One frame has no partner: the error says why there is no surface.
    let e = bad(&[
        "fuse",
        &s(&erp),
        "--depth",
        "stereo",
        "--max-frames",
        "1",
        "--out",
        &out,
    ]);
    assert!(
        e.contains("stereo gave no depth") && e.contains("too few frames"),
        "{e}"
    );
    let e = bad(&["eval-depth", &s(&erp), "--stereo", "(downsampling: 2)"]);
    assert!(e.contains("downsampling"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
