//! Frames captured by the capture plugin: bit-identical for any thread count, other robots
//! and the camera operator rendered where they are at the capture instant, image textures
//! from files, and located errors for bad camera or texture settings.

use panofleet::capture::{CaptureOutbox, CapturedFrame};
use panofleet::prelude::*;
use panofleet::render::SemanticLabel;

fn scene(cameras: &str, obstacles: &str) -> String {
    format!(
        r#"Scene(
    name: "frames",
    seed: 9,
    map: Ascii([
        "..........",
        "..........",
        "....@.....",
        "..........",
        "..........",
    ]),
    agents: Explicit([(start: (1, 1), goal: (3, 8)), (start: (1, 3), goal: (1, 3))]),
    fov: 3,
    policy: Greedy(),
    max_steps: 4,
    obstacles: [{obstacles}],
    cameras: [{cameras}],
)"#
    )
}

fn frames(text: &str, threads: usize, ticks: u32) -> Vec<CapturedFrame> {
    let mut sim = panofleet::testkit::build(Scene::from_ron(text, None).unwrap(), threads).unwrap();
    let mut out = Vec::new();
    for _ in 0..ticks {
        if !sim.tick() {
            break;
        }
        out.extend(sim.resource::<CaptureOutbox>().frames.iter().cloned());
    }
    out
}

fn hash(frames: &[CapturedFrame]) -> Vec<u64> {
    frames
        .iter()
        .flat_map(|f| {
            std::iter::once(f.image.as_ref().unwrap().content_hash()).chain(
                f.views
                    .iter()
                    .map(|v| v.image.as_ref().unwrap().content_hash()),
            )
        })
        .collect()
}

#[test]
fn frames_are_identical_for_one_and_three_threads() {
    let text = scene(
        r#"(mount: Agent(0), every: Metres(0.4), kind: Erp(width: 160, height: 80, view_size: 32)),
           (mount: Agent(1), kind: Perspective(width: 40, height: 30))"#,
        "Box(min: (6.0, 1.0), max: (7.0, 1.6), height: 0.8, material: Wood)",
    );
    let a = frames(&text, 1, 4);
    let b = frames(&text, 3, 4);
    assert!(a.len() >= 6, "{} frames", a.len());
    assert_eq!(hash(&a), hash(&b));
    assert_eq!(
        a.iter().map(|f| f.pose).collect::<Vec<_>>(),
        b.iter().map(|f| f.pose).collect::<Vec<_>>()
    );
}

#[test]
fn every_metres_captures_along_the_continuous_path() {
    let text = scene(
        "(mount: Agent(0), every: Metres(0.4), kind: Erp(width: 32, height: 16, views: None))",
        "",
    );
    let f = frames(&text, 1, 4);
    // Agent 0 moves 1 m per tick: frames at 0, 0.4, 0.8, … m of path.
    let p: Vec<_> = f.iter().map(|f| f.pose.centre()).collect();
    for w in p.windows(2) {
        let d = (w[1] - w[0]).truncate().length();
        assert!((d - 0.4).abs() < 1e-4 || d < 0.4, "{d}");
    }
    assert!(f.len() >= 8);
    assert!(f.windows(2).all(|w| w[1].time_ns > w[0].time_ns));
    assert!(f.iter().all(|x| (x.pose.centre().z - 1.0).abs() < 1e-9));
}

#[test]
fn other_robots_and_the_operator_are_rendered_with_their_labels() {
    // Camera on agent 0 looking +x; agent 1 stands 2 m ahead. Operator behind the camera.
    let text = scene(
        r#"(mount: Agent(0), height: 1.5, kind: Erp(width: 256, height: 128, views: Four, view_size: 64),
            operator: Some((distance: 0.5, bearing_deg: 180)))"#,
        "",
    );
    let f = &frames(&text, 1, 1)[0];
    let view = |n: &str| {
        f.views
            .iter()
            .find(|v| v.name == n)
            .unwrap()
            .image
            .clone()
            .unwrap()
    };
    let count = |img: &panofleet::render::RenderedImage, l: SemanticLabel| {
        img.labels.iter().filter(|&&x| x == l as u8).count()
    };
    assert!(
        count(&view("front"), SemanticLabel::Robot) > 20,
        "robot 1 ahead"
    );
    assert!(
        count(&view("back"), SemanticLabel::Operator) > 200,
        "operator behind"
    );
    assert_eq!(count(&view("front"), SemanticLabel::Operator), 0);
    assert!(
        count(&view("front"), SemanticLabel::Wall) > 0,
        "the blocked cell"
    );
}

#[test]
fn image_textures_are_loaded_relative_to_the_scene_file() {
    let dir = std::env::temp_dir().join(format!("panofleet-texture-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A pure red texture on a box in front of the camera.
    image::RgbImage::from_pixel(8, 8, image::Rgb([255, 0, 0]))
        .save(dir.join("red.png"))
        .unwrap();
    let text = scene(
        "(mount: Agent(1), height: 0.5, mount_yaw_deg: -90, kind: Perspective(fov_deg: 30, width: 32, height: 24))",
        r#"Box(min: (3.0, 2.0), max: (4.0, 3.0), height: 1.5, material: Texture("red.png"))"#,
    );
    let path = dir.join("scene.ron");
    std::fs::write(&path, &text).unwrap();
    let mut sim = panofleet::testkit::load(&path).unwrap();
    sim.tick();
    let f = sim.resource::<CaptureOutbox>().frames[0].clone();
    let img = f.image.unwrap();
    let centre = ((12 * 32 + 16) * 3) as usize;
    let px = &img.rgb[centre..centre + 3];
    assert_eq!(img.labels[12 * 32 + 16], SemanticLabel::Box as u8);
    assert!(
        px[0] > 60 && px[1] < 10 && px[2] < 10,
        "red texture, lit: {px:?}"
    );
    // A missing texture names the scene file, the field and the image.
    std::fs::write(&path, text.replace("red.png", "missing.png")).unwrap();
    let e = panofleet::testkit::load(&path).err().unwrap().to_string();
    assert!(
        e.contains("scene.ron:")
            && e.contains("obstacles[0].material")
            && e.contains("missing.png"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_camera_settings_point_at_the_field() {
    let cases = [
        ("(mount: Agent(0), height: 3.0)", "cameras[0].height"),
        ("(mount: Stand(x: 4.5, y: 2.5))", "cameras[0].mount"),
        (
            "(mount: Stand(x: 1.0, y: 1.0), every: Metres(1.0))",
            "cameras[0].every",
        ),
        (
            "(mount: Agent(0), kind: Perspective(fov_deg: 190))",
            "cameras[0].kind.fov_deg",
        ),
        (
            "(mount: Agent(0), kind: Erp(width: 4, height: 2))",
            "cameras[0].kind",
        ),
        (
            "(mount: Agent(0), operator: Some((distance: 0.1)))",
            "cameras[0].operator",
        ),
        (
            "(name: \"a\", mount: Agent(0)), (name: \"a\", mount: Agent(1))",
            "cameras[1].name",
        ),
    ];
    for (cams, field) in cases {
        let e = panofleet::testkit::from_ron(&scene(cams, ""))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains(field), "{cams}: {e}");
    }
}

#[test]
fn an_orbiting_camera_is_carried_round_its_circle_looking_ahead() {
    // Map 10 × 5 cells of 1 m, a block at (row 2, col 4): the circle round (7.0, 2.5) of
    // radius 1.5 stays on free cells. 4 s per loop, 2 frames a second, 4 ticks of 1 s.
    let text = scene(
        r#"(mount: Orbit(x: 7.0, y: 2.5, radius: 1.5, period_s: 4.0, start_deg: 0), every: Hz(2.0),
            kind: Perspective(width: 16, height: 12))"#,
        "",
    );
    let shots = frames(&text, 1, 4);
    assert_eq!(shots.len(), 8, "a loop's worth and again");
    for (k, f) in shots.iter().enumerate() {
        let angle = std::f64::consts::TAU * k as f64 / 8.0;
        let c = f.pose.centre();
        assert!(
            (c.x - (7.0 + 1.5 * angle.cos())).abs() < 1e-6,
            "frame {k}: {c}"
        );
        assert!(
            (c.y - (2.5 + 1.5 * angle.sin())).abs() < 1e-6,
            "frame {k}: {c}"
        );
        assert!((c.z - 1.0).abs() < 1e-9);
        // Forward: the optical axis is the circle's tangent (counter-clockwise).
        let axis = f.pose.camera_to_world.z_axis.truncate();
        let tangent = panofleet::engine::glam::DVec3::new(-angle.sin(), angle.cos(), 0.0);
        assert!((axis - tangent).length() < 1e-6, "frame {k}: {axis}");
    }
}

#[test]
fn an_orbit_through_a_blocked_cell_or_by_distance_is_refused_with_the_fix() {
    let error = |camera: &str| {
        let text = scene(camera, "");
        match Scene::from_ron(&text, None) {
            Err(e) => e.to_string(),
            Ok(s) => panofleet::testkit::build(s, 1).err().unwrap().to_string(),
        }
    };
    // Round (4.5, 2.5): the circle of radius 1 runs through the blocked cell (row 2, col 4).
    let e = error("(mount: Orbit(x: 4.5, y: 1.5, radius: 1.0, period_s: 10.0), every: Hz(1.0))");
    assert!(
        e.contains("cameras[0].mount") && e.contains("blocked cell"),
        "{e}"
    );
    let e = error("(mount: Orbit(x: 7.0, y: 2.5, radius: 1.5, period_s: 4.0), every: Metres(0.5))");
    assert!(e.contains("cameras[0].every") && e.contains("Hz"), "{e}");
    let e = error("(mount: Orbit(x: 7.0, y: 2.5, radius: -1.0, period_s: 4.0), every: Hz(1.0))");
    assert!(e.contains("radius"), "{e}");
}

#[test]
fn a_scanning_phone_sweeps_heading_and_pitch_and_its_pictures_fit_its_poses() {
    use panofleet::capture::FrameKind;
    use panofleet::engine::glam::DVec3;
    let text = scene(
        r#"(mount: Orbit(x: 7.0, y: 2.5, radius: 1.5, period_s: 4.0, start_deg: 0, facing: Outward), every: Hz(4.0),
            kind: Perspective(width: 64, height: 48, scan: (yaw_deg: 60, pitch_min_deg: -40, pitch_max_deg: 30, yaw_period_s: 3.0, pitch_period_s: 2.2)))"#,
        "",
    );
    let shots = frames(&text, 2, 4);
    assert_eq!(shots.len(), 16);
    let (mut lowest, mut highest) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut floor_pixels = 0;
    for (k, f) in shots.iter().enumerate() {
        let axis = f.pose.camera_to_world.z_axis.truncate();
        lowest = lowest.min(axis.z);
        highest = highest.max(axis.z);
        assert!(
            axis.z >= (-40f64).to_radians().sin() - 1e-6
                && axis.z <= 30f64.to_radians().sin() + 1e-6,
            "frame {k}: {axis}"
        );
        // Every floor pixel's depth, back-projected through the frame's pose, lies on the
        // floor: the picture fits the pose it is stored with.
        let FrameKind::Pinhole(k_) = f.kind else {
            panic!("a pinhole frame")
        };
        let image = f.image.as_ref().unwrap();
        for r in 0..k_.height as usize {
            for c in 0..k_.width as usize {
                let (w, h) = (k_.width as usize, k_.height as usize);
                let i = r * w + c;
                let floor = |j: usize| image.labels[j] == SemanticLabel::Floor as u8;
                // Inside the floor, not on its edge (labels are the nearest ERP pixel's).
                if r == 0 || c == 0 || r + 1 == h || c + 1 == w {
                    continue;
                }
                if ![i, i - 1, i + 1, i - w, i + w].into_iter().all(floor) {
                    continue;
                }
                let d = image.depth[i] as f64;
                let ray = DVec3::new((c as f64 - k_.cx) / k_.fx, (r as f64 - k_.cy) / k_.fy, 1.0);
                let p = f.pose.camera_to_world.transform_point3(ray * d);
                // (Depth is resampled from a 274-pixel ERP at this tiny size: slack of 2% of
                // the range on a grazing floor.)
                let range = (ray * d).length();
                assert!(p.z.abs() < 0.02 * range, "frame {k} pixel ({c}, {r}): {p}");
                floor_pixels += 1;
            }
        }
    }
    assert!(
        lowest < -0.4 && highest > 0.2,
        "pitch swept {lowest}…{highest}"
    );
    assert!(floor_pixels > 1000, "the sweep looks down at the floor");
}
