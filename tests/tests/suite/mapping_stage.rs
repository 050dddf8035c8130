//! The Map stage: frames the cameras capture while the robots move are fused into the fleet's
//! TSDF map in the same tick; the map is the same for any thread count; per-robot maps keep
//! each carrier's frames apart; bad `mapping` values are located errors.

use panofleet::mapping::{FleetMaps, MapOwner};
use panofleet::prelude::*;
use panofleet::reconstruction::{EvalOptions, MeshOptions, evaluate_meshes, extract_mesh};

/// A 4 m × 3 m room with a box; two robots cross it carrying small ERP cameras.
fn scene(mapping: &str) -> String {
    format!(
        r#"Scene(
    seed: 5,
    map: Ascii([
        "@@@@@@@@@@",
        "@........@",
        "@........@",
        "@........@",
        "@........@",
        "@........@",
        "@@@@@@@@@@",
    ]),
    cell_size: 0.5,
    room_height: 2.5,
    obstacles: [Box(min: (2.0, 1.5), max: (3.0, 2.0), height: 0.6, material: Wood)],
    agents: Explicit([(start: (1, 1), goal: (5, 8)), (start: (5, 1), goal: (1, 8))]),
    fov: 3,
    policy: Pibt(),
    max_steps: 12,
    robot: (radius: 0.2, height: 0.4, max_speed: 1.0),
    cameras: [
        (name: "a", mount: Agent(0), height: 1.2, every: Ticks(2),
         kind: Erp(width: 160, height: 80, views: Four, view_size: 48)),
        (name: "b", mount: Agent(1), height: 1.0, every: Ticks(3),
         kind: Erp(width: 160, height: 80, views: None)),
    ],
    mapping: {mapping},
)"#
    )
}

fn run(mapping: &str, threads: usize) -> Sim {
    let scene = Scene::from_ron(&scene(mapping), None).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = panofleet::testkit::build(scene, threads).unwrap_or_else(|e| panic!("{e}"));
    sim.run_to_end();
    sim
}

#[test]
fn captured_frames_are_fused_into_the_fleet_map_in_the_same_tick() {
    let scene = Scene::from_ron(&scene("(voxel: 0.05)"), None).unwrap();
    let mut sim = panofleet::testkit::build(scene, 1).unwrap();
    assert!(sim.resource::<FleetMaps>().maps.is_empty());
    sim.tick();
    // Both cameras capture at tick 0: two ERP frames fused before the tick ends.
    let maps = sim.resource::<FleetMaps>();
    assert_eq!(maps.stats.captures, 2);
    assert_eq!(
        maps.stats.images, 2,
        "ERP frames only (views: Erp by default)"
    );
    assert_eq!(maps.stats.image_bytes, 2 * 160 * 80 * 5);
    assert!(maps.stats.update_bytes > 0);
    let fleet = maps.map(MapOwner::Fleet).expect("the shared map");
    assert!(fleet.memory().blocks > 0);
    sim.run_to_end();
    let maps = sim.resource::<FleetMaps>();
    assert_eq!(maps.maps.len(), 1);
    // 12 ticks: camera a at 0, 2, …, 10 (6), camera b at 0, 3, 6, 9 (4).
    assert_eq!(maps.stats.captures, 10);
}

/// The fleet map's mesh against the scene's ground truth.
fn fleet_map_report(sim: &Sim) -> panofleet::reconstruction::EvalReport {
    let maps = sim.resource::<FleetMaps>();
    let par = Parallelism::with_threads(2);
    let mesh = extract_mesh(
        maps.map(MapOwner::Fleet).unwrap(),
        &MeshOptions::default(),
        &par,
    );
    let rig = sim.resource::<panofleet::capture::CaptureRig>();
    let gt = panofleet::mapping::ground_truth_mesh(rig);
    evaluate_meshes(&mesh, &gt, None, &EvalOptions::default(), &par).unwrap()
}

#[test]
fn the_fused_map_is_the_room() {
    let report = fleet_map_report(&run("(voxel: 0.04)", 2));
    // The whole room is in view of two 360° cameras; precision is what the ERPs fused.
    assert!(report.precision > 0.97, "{report:?}");
    assert!(report.accuracy < 0.03, "{report:?}");
}

#[test]
fn maps_and_worlds_are_the_same_for_any_thread_count() {
    let hash = |threads| {
        let mut sim = run(
            "(voxel: 0.05, views: Both, depth: Sensor(KinectV1), poses: Drift(yaw_deg_per_sqrt_m: 1.0, position_m_per_sqrt_m: 0.01), carve: true)",
            threads,
        );
        (sim.world_hash(), sim.resource::<FleetMaps>().content_hash())
    };
    let one = hash(1);
    assert_eq!(one, hash(2));
    assert_eq!(one, hash(4));
}

#[test]
fn a_360_camera_alone_maps_the_room_from_colour() {
    // Stereo reads colour and poses only; the map must still be the room.
    let mapping = "(voxel: 0.05, depth: Stereo(downsample: 1, min_baseline: 0.2, baseline: 0.5, max_baseline: 1.2), cameras: [\"a\"])";
    let run = |threads| {
        let text = scene(mapping).replace(
            "every: Ticks(2),\n         kind: Erp(width: 160, height: 80, views: Four, view_size: 48)",
            "every: Ticks(1),\n         kind: Erp(width: 384, height: 192, views: None)",
        );
        let scene = Scene::from_ron(&text, None).unwrap_or_else(|e| panic!("{e}"));
        let mut sim = panofleet::testkit::build(scene, threads).unwrap_or_else(|e| panic!("{e}"));
        sim.run_to_end();
        sim
    };
    let sim = run(2);
    let maps = sim.resource::<FleetMaps>();
    let report = fleet_map_report(&sim);
    // Twelve small frames of a room with plain walls give precision ≈ 0.7 and recall ≈ 0.4
    // at 5 cm; wrong depths (or the ground truth read by mistake: F ≈ 0.99) fail.
    assert!(
        report.precision > 0.6 && report.precision < 0.95,
        "{report:?}"
    );
    assert!(report.recall > 0.3, "{report:?}");
    // The same map for any thread count.
    let hash = |threads| run(threads).resource::<FleetMaps>().content_hash();
    assert_eq!(maps.content_hash(), hash(1));
}

#[test]
fn per_robot_maps_keep_each_carriers_frames() {
    let sim = run("(voxel: 0.05, maps: PerRobot)", 1);
    let maps = sim.resource::<FleetMaps>();
    let owners: Vec<MapOwner> = maps.maps.keys().copied().collect();
    assert_eq!(owners, vec![MapOwner::Agent(0), MapOwner::Agent(1)]);
    // Robot 0's own map is exactly the shared map of its camera alone.
    let only_a = run("(voxel: 0.05, cameras: [\"a\"])", 1);
    let alone = only_a.resource::<FleetMaps>().map(MapOwner::Fleet).unwrap();
    let own = maps.map(MapOwner::Agent(0)).unwrap();
    assert_eq!(own.content_hash(), alone.content_hash());
    let both = run("(voxel: 0.05)", 1);
    assert_ne!(
        both.resource::<FleetMaps>()
            .map(MapOwner::Fleet)
            .unwrap()
            .content_hash(),
        own.content_hash()
    );
}

#[test]
fn bad_mapping_values_are_located_errors() {
    let error = |mapping: &str| {
        Scene::from_ron(&scene(mapping), Some("m.ron".into()))
            .and_then(|s| {
                panofleet::testkit::build(s, 1)
                    .map(drop)
                    .map_err(|e| match e {
                        SimError::Scene(e) => e,
                        e => panic!("{e}"),
                    })
            })
            .unwrap_err()
            .to_string()
    };
    let e = error("(voxel: 3.0)");
    assert!(e.contains("mapping.voxel") && e.contains("0.005"), "{e}");
    let e = error("(ignore_labels: [\"robot\", \"people\"])");
    assert!(
        e.contains("mapping.ignore_labels[1]") && e.contains("operator"),
        "{e}"
    );
    let e = error("(cameras: [\"c\"])");
    assert!(
        e.contains("mapping.cameras[0]") && e.contains("cam0"),
        "{e}"
    );
    let e = error("(depth: Sonar)");
    assert!(e.contains("GroundTruth") && e.contains("Sensor"), "{e}");
    let e = error("(depth: Stereo(hypotheses: 1))");
    assert!(
        e.contains("mapping.depth") && e.contains("hypotheses") && e.contains("Stereo("),
        "{e}"
    );
    let e = error("(depth: Stereo(downsampling: 2))");
    assert!(
        e.contains("downsampling") && e.contains("downsample"),
        "{e}"
    );
}

#[test]
fn stereo_is_written_with_its_fields_and_round_trips() {
    use panofleet::reconstruction::DepthModel;
    use panofleet::reconstruction::stereo::StereoSettings;
    let two = StereoSettings {
        downsample: 2,
        ..StereoSettings::default()
    };
    for (text, want) in [
        ("(depth: Stereo())", StereoSettings::default()),
        ("(depth: Stereo(downsample: 2))", two),
    ] {
        let mut scene = Scene::from_ron(&scene(text), None).unwrap();
        let spec = panofleet::mapping::spec::mapping_spec(&scene)
            .unwrap()
            .unwrap();
        assert_eq!(spec.depth, DepthModel::Stereo(want), "{text}");
        // A command-line override is written back into the scene and read again.
        scene.mapping = Some(panofleet::engine::scene::PluginSection::of(&spec));
        let again = panofleet::mapping::spec::mapping_spec(&scene)
            .unwrap()
            .unwrap();
        assert_eq!(again, spec);
    }
}
