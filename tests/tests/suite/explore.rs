//! Fleet exploration: lifelong goals every policy follows, episode ends by tick budget or
//! coverage, and a fleet that explores a small flat from its shared map until the map covers
//! the visible surface — collision-free, checked by the validator, the same for any thread
//! count.

use panofleet::explore::Exploration;
use panofleet::mapping::FleetMaps;
use panofleet::prelude::*;
use panofleet::systems::metrics::TrajectoryLog;
use panofleet::systems::validation::{GoalRule, validate_episode};

/// Two rooms joined by a door, 0.5 m cells; `robots` robots in the left room carrying small
/// 360° cameras; the given planner and policy. Robots of 0.3 m on 0.5 m cells clear each
/// other when one follows another round a corner (0.35 m apart at the closest).
fn flat(planner: &str, policy: &str, robots: usize, end: &str) -> Scene {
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
    Scene::from_ron(&text, None).unwrap_or_else(|e| panic!("{e}"))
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
    for policy in ["Greedy()", "Pibt()", "Pibt(swap: true)"] {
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
    let e = Scene::from_ron(&base("end: Coverage(0.9)"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("`end`") && e.contains("Explore"), "{e}");
    let e = Scene::from_ron(&base("end: Coverage(1.5), mission: Explore()"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("(0, 1]"), "{e}");
    let e = Scene::from_ron(&base("mission: Explore(planner: Frontier)"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("`mission`") && e.contains("mapping"), "{e}");
    let e = Scene::from_ron(
        &base("mission: Explore(planner: Sweep, update_every: 0)"),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("mission.update_every"), "{e}");
    // A sweep needs no map.
    Scene::from_ron(&base("mission: Explore(planner: Sweep)"), None).unwrap();
}
