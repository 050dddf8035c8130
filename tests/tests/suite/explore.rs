//! Fleet exploration: lifelong goals every policy follows, episode ends by tick budget or
//! coverage, and a fleet that explores a small flat from its shared map until the map covers
//! the visible surface — collision-free, checked by the validator, the same for any thread
//! count.

use panofleet::explore::Exploration;
use panofleet::mapping::FleetMaps;
use panofleet::prelude::*;
use panofleet::systems::metrics::TrajectoryLog;
use panofleet::systems::metrics::validation::{GoalRule, validate_episode};

/// Two rooms joined by a door, 0.5 m cells; `robots` robots in the left room carrying small
/// 360° cameras; the given planner and policy. Robots of 0.3 m on 0.5 m cells clear each
/// other when one follows another round a corner (0.35 m apart at the closest).
fn flat(planner: &str, policy: &str, robots: usize, end: &str) -> Scene {
    let text = flat_text(planner, policy, robots, end);
    Scene::from_ron(&text, None).unwrap_or_else(|e| panic!("{e}"))
}

/// The text of [`flat`].
fn flat_text(planner: &str, policy: &str, robots: usize, end: &str) -> String {
    let agents: Vec<String> = (0..robots)
        .map(|i| format!("(start: (5, {c}), goal: (5, {c}))", c = 1 + i))
        .collect();
    let text = format!(
        r#"Scene(
    seed: 3,
    map: Ascii([
        "@@@@@@@@@@@@@@@@",
        "@......@.......@",
        "@......@.......@",
        "@..............@",
        "@......@.......@",
        "@......@.......@",
        "@@@@@@@@@@@@@@@@",
    ]),
    cell_size: 0.5,
    room_height: 2.4,
    obstacles: [Box(min: (5.0, 1.0), max: (6.0, 2.0), height: 0.7, material: Wood)],
    agents: Explicit([{agents}]),
    fov: 3,
    policy: {policy},
    max_steps: 160,
    end: {end},
    robot: (radius: 0.15, height: 0.4, max_speed: 1.0),
    cameras: [(name: "eye", mount: EveryAgent, height: 1.0, every: Metres(0.5),
               kind: Erp(width: 128, height: 64, views: None))],
    mapping: (voxel: 0.05),
    mission: Explore(planner: {planner}, update_every: 2, coverage_every: 4),
)"#,
        agents = agents.join(", ")
    );
    text
}

#[test]
fn a_fleet_explores_the_flat_from_its_map_until_the_target_coverage() {
    for planner in ["Frontier", "Viewpoints", "Sweep"] {
        let scene = flat(planner, "Pibt()", 2, "Coverage(0.9)");
        let starts = scene.instance().unwrap().agents.starts;
        let mut sim = panofleet::testkit::build(scene, 2).unwrap();
        sim.world_mut().insert_resource(TrajectoryLog::default());
        let ticks = sim.run_to_end();
        let ex = sim.resource::<Exploration>();
        assert!(
            ex.coverage() >= 0.9,
            "{planner}: coverage {} after {ticks} ticks",
            ex.coverage()
        );
        assert!(
            ticks < 160,
            "{planner}: the coverage target ends the episode"
        );
        assert!(ex.goals_given >= 2, "{planner}");
        assert!(
            ex.target.visible_share > 0.5,
            "{planner}: {}",
            ex.target.visible_share
        );
        // Coverage only grows (the map only gains observations).
        assert!(
            ex.history
                .windows(2)
                .all(|w| w[1].coverage + 1e-9 >= w[0].coverage)
        );
        let summary = panofleet::testkit::summarize(&mut sim);
        assert_eq!(summary.physical_collisions, 0, "{planner}");
        assert_eq!(
            summary.grid_collisions, 0,
            "{planner}: PIBT never makes a reverted move"
        );
        validate_episode(&sim, &starts, GoalRule::NotRequired)
            .unwrap_or_else(|e| panic!("{planner}: {e}"));
    }
}

#[test]
fn a_fleet_mapping_from_colour_alone_sets_out_and_explores() {
    // Depth from colour gives nothing before a camera has moved: the map-reading planners
    // must get the fleet going (a start-up walk) rather than wait on an empty map.
    for planner in ["Frontier", "Viewpoints"] {
        let text = flat_text(planner, "Pibt()", 2, "TickBudget")
            .replace(
                "mapping: (voxel: 0.05)",
                "mapping: (voxel: 0.05, depth: Stereo())",
            )
            .replace("width: 128, height: 64", "width: 256, height: 128")
            .replace("every: Metres(0.5)", "every: Metres(0.25)");
        assert!(text.contains("Stereo()") && text.contains("width: 256"));
        let scene = Scene::from_ron(&text, None).unwrap_or_else(|e| panic!("{e}"));
        let starts = scene.instance().unwrap().agents.starts;
        let mut sim = panofleet::testkit::build(scene, 2).unwrap();
        sim.world_mut().insert_resource(TrajectoryLog::default());
        sim.run(80);
        let ex = sim.resource::<Exploration>();
        assert!(ex.goals_given >= 2, "{planner}: {} goals", ex.goals_given);
        let last = ex.history.last().expect("coverage was measured");
        assert!(last.images > 2, "{planner}: {} images", last.images);
        assert!(
            ex.coverage() > 0.05,
            "{planner}: coverage {} from colour",
            ex.coverage()
        );
        let summary = panofleet::testkit::summarize(&mut sim);
        assert_eq!(summary.physical_collisions, 0, "{planner}");
        validate_episode(&sim, &starts, GoalRule::NotRequired)
            .unwrap_or_else(|e| panic!("{planner}: {e}"));
    }
}

#[test]
fn an_exploration_is_the_same_for_any_thread_count() {
    let hash = |threads| {
        let mut sim =
            panofleet::testkit::build(flat("Frontier", "Pibt()", 3, "TickBudget"), threads)
                .unwrap();
        sim.run(60);
        let maps = sim.resource::<FleetMaps>().content_hash();
        let ex = sim.resource::<Exploration>();
        let history: Vec<(u32, u64)> = ex
            .history
            .iter()
            .map(|s| (s.tick, s.coverage.to_bits()))
            .collect();
        (sim.world_hash(), maps, history)
    };
    let one = hash(1);
    assert_eq!(one, hash(2));
}

/// One agent on an open map: goal A, then, once it is there, goal B.
fn lifelong(policy: &str) -> (u32, Cell, u32) {
    let text = format!(
        r#"Scene(
    seed: 1,
    map: Ascii(["..........", "..........", "..........", "..........", ".........."]),
    agents: Explicit([(start: (0, 0), goal: (2, 5)), (start: (4, 9), goal: (4, 8))]),
    fov: 3,
    policy: {policy},
    max_steps: 80,
    end: TickBudget,
)"#
    );
    let mut sim = panofleet::testkit::from_ron(&text).unwrap_or_else(|e| panic!("{policy}: {e}"));
    let mut changed_at = None;
    while sim.tick() {
        let a = sim.agents()[0];
        if changed_at.is_none() && a.position == Cell::new(2, 5) {
            let e = sim.resource::<AgentIndex>().entities[0];
            sim.world_mut().entity_mut(e).get_mut::<Goal>().unwrap().0 = Cell::new(4, 1);
            changed_at = Some(sim.episode().tick);
        }
    }
    let a = sim.agents()[0];
    assert!(
        changed_at.is_some(),
        "{policy}: never reached its first goal"
    );
    assert!(sim.episode().done && !sim.episode().target_reached);
    assert_eq!(
        sim.episode().tick,
        80,
        "{policy}: a tick budget runs its whole budget"
    );
    (a.stats.goals_reached, a.position, changed_at.unwrap())
}

#[test]
fn every_goal_seeking_policy_follows_a_goal_changed_mid_episode() {
    for policy in ["Greedy()", "Pibt()", "Pibt(swap: true)", "Lacam()"] {
        let (reached, at, _) = lifelong(policy);
        assert_eq!(at, Cell::new(4, 1), "{policy}");
        assert_eq!(reached, 2, "{policy}: both goals, each counted once");
    }
}

#[test]
fn coverage_ends_and_missions_without_mapping_are_located_errors() {
    let base = |extra: &str| {
        format!(
            "Scene(map: Ascii([\"....\", \"....\", \"....\", \"....\"]), agents: Explicit([(start: (0, 0), goal: (0, 0))]), fov: 3, policy: Pibt(), {extra})"
        )
    };
    // The engine checks `end` when the scene loads; the explore plugin checks its own
    // `mission` section when the world is built.
    let error = |extra: &str| {
        Scene::from_ron(&base(extra), None)
            .map_err(SimError::from)
            .and_then(|s| panofleet::testkit::build(s, 1).map(drop))
            .unwrap_err()
            .to_string()
    };
    let e = error("end: Coverage(0.9)");
    assert!(e.contains("`end`") && e.contains("Explore"), "{e}");
    let e = error("end: Coverage(1.5), mission: Explore()");
    assert!(e.contains("(0, 1]"), "{e}");
    let e = error("mission: Explore(planner: Sweep)");
    assert!(e.contains("`end`") && e.contains("AllOnGoals"), "{e}");
    let e = error("end: TickBudget, mission: Explore(planner: Frontier)");
    assert!(e.contains("`mission`") && e.contains("mapping"), "{e}");
    let e = error("end: TickBudget, mission: Explore(planner: Sweep, update_every: 0)");
    assert!(e.contains("mission.update_every"), "{e}");
    let e = error("end: TickBudget, mission: Explore(planner: Sweeep)");
    assert!(e.contains("`mission`") && e.contains("Sweep"), "{e}");
    // A sweep needs no map.
    let s = Scene::from_ron(
        &base("end: TickBudget, mission: Explore(planner: Sweep)"),
        None,
    )
    .unwrap();
    assert!(
        panofleet::explore::spec::mission_spec(&s)
            .unwrap()
            .is_some()
    );
}

/// The fleet-room scene at a test resolution, written where the CLI can read it.
fn small_room(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(panofleet_tests::repo_root().join("scenes/fleet-room.ron"))
        .unwrap();
    let text = text.replace(
        "kind: Erp(width: 256, height: 128, views: None)",
        "kind: Erp(width: 96, height: 48, views: None)",
    );
    assert!(text.contains("width: 96"));
    let p = dir.join("room.ron");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn panofleet_explore_runs_fleet_sizes_resumes_and_writes_the_study() {
    use panofleet_cli::run_with_args;
    let dir = std::env::temp_dir().join(format!("panofleet-explore-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = small_room(&dir);
    let out = dir.join("study");
    let doc = dir.join("fleet-study.md");
    let args = |robots: &str| {
        vec![
            "panofleet".to_string(),
            "explore".into(),
            scene.display().to_string(),
            "--robots".into(),
            robots.into(),
            "--max-steps".into(),
            "40".into(),
            "--out".into(),
            out.display().to_string(),
            "--doc".into(),
            doc.display().to_string(),
            "--quiet".into(),
        ]
    };
    run_with_args(args("1,2")).unwrap();
    let results = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert_eq!(results.lines().count(), 2);
    let runs: Vec<panofleet_lab::study::fleet::FleetRun> = results
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    for r in &runs {
        assert!(
            r.coverage > 0.3,
            "{} robots: coverage {}",
            r.robots,
            r.coverage
        );
        // Coverage grows; a later frame may move a zero crossing out of a cell, so a
        // measurement can dip a little below the one before.
        assert!(
            r.curve.windows(2).all(|w| w[1].1 + 0.02 >= w[0].1),
            "{:?}",
            r.curve
        );
        assert_eq!(r.physical_collisions + r.grid_collisions, 0);
        assert_eq!(r.validator, None);
        assert!(r.precision > 0.5 && r.fscore > 0.0 && r.image_bytes > 0);
        assert!(out.join(r.mesh.as_ref().unwrap()).is_file());
    }
    assert_eq!((runs[0].robots, runs[1].robots), (1, 2));
    let text = std::fs::read_to_string(&doc).unwrap();
    assert!(text.contains("| Frontier | `Pibt()` | 2 |"), "{text}");
    assert!(dir.join("fleet-study/coverage-0.png").is_file());
    // A rerun with one more fleet size runs only that one.
    run_with_args(args("1,2,3")).unwrap();
    let again = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert_eq!(again.lines().count(), 3);
    assert!(
        again.starts_with(&results),
        "earlier runs are kept, not redone"
    );
    // A run killed while appending leaves a torn last line: the next run cuts it (its run is
    // done again), appends on a line of its own, and a size given twice is one run.
    let path = out.join("results.jsonl");
    let kept = std::fs::read_to_string(&path).unwrap();
    let torn = kept.lines().last().unwrap();
    let cut: String = kept
        .lines()
        .take(2)
        .map(|l| format!("{l}\n"))
        .collect::<String>()
        + &torn[..torn.len() / 2];
    std::fs::write(&path, &cut).unwrap();
    run_with_args(args("1,2,3,3")).unwrap();
    let repaired = std::fs::read_to_string(&path).unwrap();
    assert_eq!(repaired.lines().count(), 3, "{repaired}");
    for line in repaired.lines() {
        serde_json::from_str::<panofleet_lab::study::fleet::FleetRun>(line).unwrap();
    }
    run_with_args(args("3")).unwrap();
    // The study's outputs never replace its input.
    let scene_text = std::fs::read(&scene).unwrap();
    let mut onto_scene = args("1");
    onto_scene[10] = scene.display().to_string();
    assert_eq!(onto_scene[9], "--doc");
    let e = run_with_args(onto_scene).unwrap_err().to_string();
    assert!(e.contains("also the command's scene"), "{e}");
    assert_eq!(std::fs::read(&scene).unwrap(), scene_text);
    // Another tick budget is another study: refused in the same folder.
    let mut other = args("1");
    other[6] = "30".into();
    let e = run_with_args(other).unwrap_err().to_string();
    assert!(
        e.contains("explore.json") && e.contains("new output folder"),
        "{e}"
    );
    // --render draws one run only; planners are named.
    let mut two = args("1,2");
    two.extend(["--render".into(), dir.join("run.gif").display().to_string()]);
    let e = run_with_args(two).unwrap_err().to_string();
    assert!(e.contains("--render draws one run"), "{e}");
    let mut bad = args("1");
    bad.extend(["--planner".into(), "Random".into()]);
    let e = run_with_args(bad).unwrap_err().to_string();
    assert!(e.contains("Frontier, Viewpoints or Sweep"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_render_of_an_exploration_is_an_animated_gif() {
    use panofleet_cli::run_with_args;
    let dir = std::env::temp_dir().join(format!("panofleet-explore-gif-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = small_room(&dir);
    let gif = dir.join("run.gif");
    let args = [
        "panofleet".to_string(),
        "explore".into(),
        scene.display().to_string(),
        "--robots".into(),
        "2".into(),
        "--max-steps".into(),
        "12".into(),
        "--out".into(),
        dir.join("out").display().to_string(),
        "--no-meshes".into(),
        "--render".into(),
        gif.display().to_string(),
        "--quiet".into(),
    ];
    run_with_args(args).unwrap();
    let bytes = std::fs::read(&gif).unwrap();
    assert!(bytes.starts_with(b"GIF89a"));
    let decoder = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(bytes)).unwrap();
    let frames = image::AnimationDecoder::into_frames(decoder)
        .collect_frames()
        .unwrap();
    assert!(frames.len() >= 6, "{} frames", frames.len());
    let _ = std::fs::remove_dir_all(&dir);
}
