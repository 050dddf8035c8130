//! ERP → perspective views agree with py360convert 1.0.4 (`e2p` and `e2c`, bilinear) on the
//! golden cases of ../shared/golden/erp/cases.json: mean absolute difference ≤ 1 grey level,
//! maximum ≤ 8 (issue 5). Every case listed there is checked; adding a case adds a check.

use std::path::Path;

use panofleet::engine::camera::ViewSpec;
use panofleet::engine::resources::Parallelism;
use panofleet::systems::render::SamplingMap;
use panofleet_tests::{read_json, shared_dir};

fn load_rgb(path: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    (img.width(), img.height(), img.into_raw())
}

/// (mean, max) absolute difference.
fn compare(ours: &[u8], theirs: &[u8]) -> (f64, u8) {
    assert_eq!(ours.len(), theirs.len());
    let mut sum = 0u64;
    let mut max = 0u8;
    for (a, b) in ours.iter().zip(theirs) {
        let d = a.abs_diff(*b);
        sum += d as u64;
        max = max.max(d);
    }
    (sum as f64 / ours.len() as f64, max)
}

fn project(erp: &(u32, u32, Vec<u8>), view: &ViewSpec) -> Vec<u8> {
    let map = SamplingMap::new(erp.0, erp.1, view);
    let mut out = vec![0u8; (view.width * view.height * 3) as usize];
    map.sample_rgb(&erp.2, &mut out, &Parallelism::serial());
    out
}

fn fov_pair(v: &serde_json::Value) -> (f32, f32) {
    match v {
        serde_json::Value::Array(a) => {
            (a[0].as_f64().unwrap() as f32, a[1].as_f64().unwrap() as f32)
        }
        n => {
            let f = n.as_f64().unwrap() as f32;
            (f, f)
        }
    }
}

#[test]
fn e2p_views_match_py360convert_golden_cases() {
    let Some(shared) = shared_dir() else { return };
    let dir = shared.join("golden/erp");
    let cases = read_json(&dir.join("cases.json"));
    let erp = load_rgb(&dir.join(cases["input"].as_str().unwrap()));
    let list = cases["cases"].as_array().unwrap();
    assert!(!list.is_empty());
    let mut report = Vec::new();
    for case in list {
        let file = case["file"].as_str().unwrap();
        assert_eq!(case["mode"].as_str(), Some("bilinear"), "{file}");
        let (fov_h, fov_v) = fov_pair(&case["fov_deg"]);
        let hw = case["out_hw"].as_array().unwrap();
        let (h, w) = (
            hw[0].as_u64().unwrap() as u32,
            hw[1].as_u64().unwrap() as u32,
        );
        let view = ViewSpec {
            name: file.to_string(),
            yaw: (case["u_deg"].as_f64().unwrap() as f32).to_radians(),
            pitch: (case["v_deg"].as_f64().unwrap() as f32).to_radians(),
            fov_h: fov_h.to_radians(),
            fov_v: fov_v.to_radians(),
            width: w,
            height: h,
        };
        let golden = load_rgb(&dir.join(file));
        assert_eq!((golden.0, golden.1), (w, h), "{file}: size");
        let (mean, max) = compare(&project(&erp, &view), &golden.2);
        report.push(format!("{file}: mean {mean:.3}, max {max}"));
        assert!(mean <= 1.0 && max <= 8, "{file}: mean {mean:.3}, max {max}");
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn cube_faces_match_py360convert_e2c() {
    let Some(shared) = shared_dir() else { return };
    let dir = shared.join("golden/erp");
    let cases = read_json(&dir.join("cases.json"));
    let erp = load_rgb(&dir.join(cases["input"].as_str().unwrap()));
    let face_w = cases["e2c"]["face_w"].as_u64().unwrap() as u32;
    let views = ViewSpec::six(face_w, 90f32.to_radians());
    let names = [
        ("F", "front"),
        ("R", "right"),
        ("B", "back"),
        ("L", "left"),
        ("U", "up"),
        ("D", "down"),
    ];
    let files = cases["e2c"]["files"].as_object().unwrap();
    assert_eq!(files.len(), 6);
    for (face, name) in names {
        let view = views.iter().find(|v| v.name == name).unwrap();
        let file = files[face].as_str().unwrap();
        let golden = load_rgb(&dir.join(file));
        let (mean, max) = compare(&project(&erp, view), &golden.2);
        eprintln!("{file} ({name}): mean {mean:.3}, max {max}");
        assert!(
            mean <= 1.0 && max <= 8,
            "{file} ({name}): mean {mean:.3}, max {max}"
        );
    }
}
