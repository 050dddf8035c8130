//! The classical planners (PIBT, LaCAM/LaCAM*) on hand-made instances with known answers, on
//! the DCC 40×40 test set, and against a brute-force optimum; every solved episode is checked
//! by the independent validator and must never be reverted by the step rules.

use std::collections::{BinaryHeap, HashMap};

use panofleet::engine::map::{AgentPlacement, Origin, TestSetInstance, parse_ascii_rows};
use panofleet::prelude::*;
use panofleet::systems::metrics::validation::{GoalRule, PlanReport, validate_episode};
use panofleet::systems::metrics::{TrajectoryLog, summarize};
use panofleet_lacam::{LacamReport, RefineConfig, SearchConfig, StopReason, solve};
use panofleet_pibt::{GridGraph, PlanningProblem};
use panofleet_tests::shipped_set;

/// The map of `rows`, padded with walls on the right and at the bottom to at least 4×4 (the
/// smallest map a scene with a 3×3 field of view accepts); coordinates are unchanged.
fn map(rows: &[&str]) -> GridMap {
    let width = rows[0].len().max(4);
    let mut padded: Vec<String> = rows.iter().map(|r| format!("{r:@<width$}")).collect();
    while padded.len() < 4 {
        padded.push("@".repeat(width));
    }
    parse_ascii_rows(&padded, &Origin::Code, 1, 1).expect("valid map")
}

/// An agent's start and goal as ((row, col), (row, col)).
type StartGoal = ((i32, i32), (i32, i32));

fn instance(rows: &[&str], agents: &[StartGoal]) -> Instance {
    Instance {
        map: map(rows),
        agents: AgentPlacement {
            starts: agents.iter().map(|a| Cell::new(a.0.0, a.0.1)).collect(),
            goals: agents.iter().map(|a| Cell::new(a.1.0, a.1.1)).collect(),
        },
    }
}

fn scene(instance: &Instance, policy: &str, max_steps: u32) -> Scene {
    let mut scene = Scene::from_instance(
        "planner test",
        instance.clone(),
        PolicySpec::parse(policy).expect("policy"),
    );
    scene.max_steps = max_steps;
    scene.physics.enabled = false;
    scene.fov = Fov::new(3).unwrap();
    scene
}

/// Runs `policy` to the end with a trajectory log.
fn run(instance: &Instance, policy: &str, max_steps: u32) -> (Sim, EpisodeSummary) {
    let mut sim = panofleet::testkit::build(scene(instance, policy, max_steps), 1)
        .unwrap_or_else(|e| panic!("{policy}: {e}"));
    sim.world_mut().insert_resource(TrajectoryLog::default());
    sim.run_to_end();
    let summary = summarize(&mut sim);
    (sim, summary)
}

/// Runs `policy`, requires a solved episode that the validator accepts and the step rules
/// never reverted, and returns the validator's costs.
fn solve_and_check(instance: &Instance, policy: &str, max_steps: u32) -> (Sim, PlanReport) {
    let (sim, summary) = run(instance, policy, max_steps);
    assert!(summary.solved, "{policy}: not solved in {max_steps} steps");
    assert_eq!(summary.grid_collisions, 0, "{policy}: a move was reverted");
    let report = validate_episode(&sim, &instance.agents.starts, GoalRule::Required)
        .unwrap_or_else(|e| panic!("{policy}: invalid episode: {e}"));
    assert_eq!(report.sum_of_costs, summary.sum_of_costs);
    (sim, report)
}

/// A corridor with one pocket: two agents swap ends; one must duck into the pocket while
/// the other waits one step, so the optimum is 4 + 1 (waits) and 4 + 2 (pocket): 11.
const CORRIDOR: [&str; 2] = [".....", "@@.@@"];

#[test]
fn lacam_swaps_through_a_corridor_pocket_optimally() {
    let inst = instance(&CORRIDOR, &[((0, 0), (0, 4)), ((0, 4), (0, 0))]);
    let (sim, report) = solve_and_check(&inst, "Lacam()", 64);
    assert_eq!(report.sum_of_costs, 11);
    assert_eq!(report.makespan, 6);
    let lacam = sim.resource::<LacamReport>();
    assert!(lacam.solved && !lacam.fallback);
    assert_eq!(lacam.sum_of_costs, 11);
}

#[test]
fn lacam_first_solution_alone_solves_the_corridor_pocket() {
    let inst = instance(&CORRIDOR, &[((0, 0), (0, 4)), ((0, 4), (0, 0))]);
    let (sim, report) = solve_and_check(&inst, "Lacam(refine: false)", 256);
    assert!(report.sum_of_costs >= 11);
    let lacam = sim.resource::<LacamReport>();
    assert_eq!(lacam.stop, Some(StopReason::FirstSolution));
    assert_eq!(lacam.first_sum_of_costs, lacam.sum_of_costs);
}

#[test]
fn pibt_with_swap_passes_in_the_corridor_pocket() {
    let inst = instance(&CORRIDOR, &[((0, 0), (0, 4)), ((0, 4), (0, 0))]);
    solve_and_check(&inst, "Pibt(swap: true)", 64);
}

/// The 8-cell ring around a blocked centre, full: the only way to move is a rotation of all
/// eight agents at once.
const RING: [&str; 3] = ["...", ".@.", "..."];
const RING_CELLS: [(i32, i32); 8] = [
    (0, 0),
    (0, 1),
    (0, 2),
    (1, 2),
    (2, 2),
    (2, 1),
    (2, 0),
    (1, 0),
];

fn ring_rotation(shift: usize) -> Instance {
    let agents: Vec<_> = (0..8)
        .map(|k| (RING_CELLS[k], RING_CELLS[(k + shift) % 8]))
        .collect();
    instance(&RING, &agents)
}

#[test]
fn full_ring_rotates_in_one_tick_per_cell() {
    for policy in ["Pibt()", "Lacam()"] {
        for shift in [1, 2] {
            let (_, report) = solve_and_check(&ring_rotation(shift), policy, 16);
            assert_eq!(report.makespan, shift, "{policy}, shift {shift}");
            assert_eq!(
                report.sum_of_costs,
                8 * shift as u64,
                "{policy}, shift {shift}"
            );
        }
    }
}

/// A convoy of three agents through a one-wide tunnel, all the same way: following into
/// vacated cells needs no waiting, so the sum of costs equals the lower bound.
#[test]
fn convoy_follows_through_a_tunnel_without_waiting() {
    let inst = instance(
        &["@@@@@@@@", "........", "@@@@@@@@"],
        &[((1, 2), (1, 7)), ((1, 1), (1, 6)), ((1, 0), (1, 5))],
    );
    for policy in ["Pibt()", "Lacam()", "Lacam(refine: false)"] {
        let (_, report) = solve_and_check(&inst, policy, 32);
        assert_eq!(report.sum_of_costs, 15, "{policy}");
        assert_eq!(report.makespan, 5, "{policy}");
    }
}

/// Two agents cross a one-wide tunnel between two rooms whose entrance cells are their goals:
/// one passes, steps into the far side bay to let the other out, and steps back; the optimum
/// is 6 + 9 = 15 (lower bound 8).
#[test]
fn two_way_tunnel_needs_a_side_bay() {
    let rows = [".@@@.", ".....", ".@@@."];
    let inst = instance(&rows, &[((1, 0), (1, 4)), ((1, 4), (1, 0))]);
    let (_, report) = solve_and_check(&inst, "Lacam()", 64);
    assert_eq!(report.sum_of_costs, 15);
    assert_eq!(brute_force_sum_of_loss(&inst), Some(15));
}

/// Optimal sum of loss (LaCAM*'s objective) by Dijkstra over joint states: independent of
/// the planners, for instances of a few agents on tiny maps.
fn brute_force_sum_of_loss(inst: &Instance) -> Option<u64> {
    let m = &inst.map;
    let starts = &inst.agents.starts;
    let goals = &inst.agents.goals;
    let n = starts.len();
    let mut best: HashMap<Vec<Cell>, u64> = HashMap::new();
    let mut open = BinaryHeap::new();
    best.insert(starts.clone(), 0);
    open.push(std::cmp::Reverse((0u64, starts.clone())));
    while let Some(std::cmp::Reverse((cost, config))) = open.pop() {
        if &config == goals {
            return Some(cost);
        }
        if best.get(&config).is_some_and(|&c| c < cost) {
            continue;
        }
        // Every joint action.
        for code in 0..5usize.pow(n as u32) {
            let mut next = config.clone();
            let mut c = code;
            for cell in next.iter_mut() {
                *cell = cell.step(Action::ALL[c % 5]);
                c /= 5;
            }
            if next.iter().any(|&v| !m.is_free(v)) {
                continue;
            }
            let vertex = (0..n).any(|i| (i + 1..n).any(|j| next[i] == next[j]));
            let swap = (0..n)
                .any(|i| (0..n).any(|j| i != j && next[i] == config[j] && next[j] == config[i]));
            if vertex || swap {
                continue;
            }
            let step: u64 = (0..n)
                .filter(|&i| !(config[i] == goals[i] && next[i] == goals[i]))
                .count() as u64;
            let total = cost + step;
            if best.get(&next).is_none_or(|&c| total < c) {
                best.insert(next.clone(), total);
                open.push(std::cmp::Reverse((total, next)));
            }
        }
    }
    None
}

struct Problem {
    graph: GridGraph,
    tables: Vec<DistanceTable>,
    starts: Vec<u32>,
    goals: Vec<u32>,
}

impl Problem {
    fn new(inst: &Instance) -> Self {
        let graph = GridGraph::new(&inst.map);
        let tables = inst
            .agents
            .goals
            .iter()
            .map(|g| DistanceTable::compute(&inst.map, *g))
            .collect();
        let starts = inst.agents.starts.iter().map(|c| graph.index(*c)).collect();
        let goals = inst.agents.goals.iter().map(|c| graph.index(*c)).collect();
        Self {
            graph,
            tables,
            starts,
            goals,
        }
    }

    fn solve(&self, config: &SearchConfig, seed: u64) -> panofleet_lacam::SearchOutcome {
        let slices: Vec<&[u32]> = self.tables.iter().map(|t| t.as_slice()).collect();
        let p = PlanningProblem {
            graph: &self.graph,
            distances: &slices,
            goals: &self.goals,
        };
        solve(&p, &self.starts, config, seed)
    }
}

/// Small random instances: a 4×4 map with up to three blocked cells, three agents.
fn small_instance(seed: u64) -> Option<Instance> {
    use rand::RngExt;
    let mut rng = panofleet::engine::rng::stream(seed, "test.small-instance", 0);
    let mut m = GridMap::new(4, 4);
    for _ in 0..3 {
        m.set_blocked(
            Cell::new(rng.random_range(0..4), rng.random_range(0..4)),
            true,
        );
    }
    let free: Vec<Cell> = m.free_cells().collect();
    if free.len() < 6 || m.components().1 != 1 {
        return None;
    }
    let mut pick = |taken: &mut Vec<Cell>| loop {
        let c = free[rng.random_range(0..free.len() as u32) as usize];
        if !taken.contains(&c) {
            taken.push(c);
            return c;
        }
    };
    let (mut s, mut g) = (Vec::new(), Vec::new());
    let starts: Vec<Cell> = (0..3).map(|_| pick(&mut s)).collect();
    let goals: Vec<Cell> = (0..3).map(|_| pick(&mut g)).collect();
    Some(Instance {
        map: m,
        agents: AgentPlacement { starts, goals },
    })
}

#[test]
fn lacam_star_reaches_the_brute_force_optimum_when_exhausted() {
    let exhaustive = SearchConfig {
        refine: true,
        refine_iterations: 2_000_000,
        lns: RefineConfig {
            iterations: 0,
            ..RefineConfig::default()
        },
        ..SearchConfig::default()
    };
    let mut checked = 0;
    for seed in 0..40 {
        let Some(inst) = small_instance(seed) else {
            continue;
        };
        let Some(optimum) = brute_force_sum_of_loss(&inst) else {
            continue;
        };
        let problem = Problem::new(&inst);
        let outcome = problem.solve(&exhaustive, seed);
        assert_eq!(outcome.stop, Some(StopReason::Exhausted), "seed {seed}");
        let best = outcome.best.expect("solvable");
        assert_eq!(best.sum_of_loss(&problem.goals), optimum, "seed {seed}");
        let first = outcome.first.expect("solvable");
        assert!(first.sum_of_loss(&problem.goals) >= optimum);
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} instances checked");
}

#[test]
fn lacam_exhausts_an_unsolvable_instance_and_falls_back_to_pibt() {
    // Two agents in a two-cell corridor must swap: impossible.
    let inst = instance(&[".."], &[((0, 0), (0, 1)), ((0, 1), (0, 0))]);
    let outcome = Problem::new(&inst).solve(&SearchConfig::default(), 0);
    assert_eq!(outcome.stop, Some(StopReason::Exhausted));
    assert!(outcome.best.is_none() && outcome.first.is_none());
    let (sim, summary) = run(&inst, "Lacam()", 10);
    assert!(!summary.solved);
    assert_eq!(summary.grid_collisions, 0);
    let report = sim.resource::<LacamReport>();
    assert!(report.planned && report.fallback && !report.solved);
    validate_episode(&sim, &inst.agents.starts, GoalRule::NotRequired).expect("legal moves");
}

#[test]
fn lacam_reports_a_goal_in_another_component_as_unreachable() {
    let inst = instance(&[".@."], &[((0, 0), (0, 2))]);
    let outcome = Problem::new(&inst).solve(&SearchConfig::default(), 0);
    assert_eq!(outcome.stop, Some(StopReason::Unreachable));
}

#[test]
fn lacam_with_too_small_a_budget_falls_back_to_pibt_and_says_so() {
    let inst = instance(&CORRIDOR, &[((0, 0), (0, 4)), ((0, 4), (0, 0))]);
    let (sim, summary) = run(&inst, "Lacam(iterations: 1)", 64);
    let report = sim.resource::<LacamReport>();
    assert_eq!(report.stop, Some(StopReason::Iterations));
    assert!(report.fallback && !report.solved);
    assert_eq!(summary.grid_collisions, 0);
    validate_episode(&sim, &inst.agents.starts, GoalRule::NotRequired).expect("legal moves");
}

#[test]
fn lacam_plans_again_when_an_agent_leaves_the_plan() {
    let inst = instance(
        &["......", "......", "......"],
        &[((0, 0), (2, 5)), ((2, 5), (0, 0)), ((1, 0), (1, 5))],
    );
    let mut sim = panofleet::testkit::build(scene(&inst, "Lacam()", 64), 1).unwrap();
    assert!(sim.tick());
    // Push agent 2 back to where it started, as an outside disturbance would.
    let mut q = sim.world_mut().query::<(&AgentId, &mut GridPos)>();
    for (id, mut pos) in q.iter_mut(sim.world_mut()) {
        if id.0 == 2 {
            pos.0 = Cell::new(1, 0);
        }
    }
    sim.run_to_end();
    let summary = summarize(&mut sim);
    assert!(summary.solved);
    assert_eq!(summary.grid_collisions, 0);
    let report = sim.resource::<LacamReport>();
    assert_eq!(report.replans, 1);
    assert!(report.solved && !report.fallback);
}

fn dcc_instance(dir: &std::path::Path, agents: usize, k: u32) -> Instance {
    let t = TestSetInstance::load(dir, 40, agents, k).expect("test-set instance");
    Instance {
        map: t.map,
        agents: t.agents,
    }
}

#[test]
fn lacam_solves_dcc_40x40_instances_and_the_replay_is_never_reverted() {
    let dir = shipped_set("dcc-testset");
    for (agents, instances) in [(4, 0..2), (16, 0..2), (32, 0..2), (64, 0..3)] {
        for k in instances {
            let inst = dcc_instance(&dir, agents, k);
            let (sim, report) = solve_and_check(&inst, "Lacam()", 1024);
            let lacam = sim.resource::<LacamReport>();
            assert!(lacam.solved && !lacam.fallback && lacam.replans == 0);
            // The engine ran exactly the plan.
            assert_eq!(report.sum_of_costs, lacam.sum_of_costs, "{agents}a-{k}");
            assert_eq!(report.makespan as u64, lacam.makespan, "{agents}a-{k}");
            assert!(lacam.sum_of_costs <= lacam.first_sum_of_costs);
            assert!(lacam.lower_bound <= lacam.sum_of_costs);
        }
    }
}

#[test]
fn pibt_solves_dcc_40x40_instances() {
    let dir = shipped_set("dcc-testset");
    for agents in [4, 8, 16] {
        for k in 0..3 {
            solve_and_check(&dcc_instance(&dir, agents, k), "Pibt()", 256);
        }
    }
    for agents in [32, 64] {
        for k in 0..3 {
            solve_and_check(&dcc_instance(&dir, agents, k), "Pibt(swap: true)", 256);
        }
    }
}

#[test]
fn pibt_never_makes_a_move_the_step_rules_revert() {
    let dir = shipped_set("dcc-testset");
    // Crowded instances, solved or not: every joint action is conflict-free.
    for k in 0..3 {
        let inst = dcc_instance(&dir, 64, k);
        for policy in ["Pibt()", "Pibt(swap: true)"] {
            let (sim, summary) = run(&inst, policy, 100);
            assert_eq!(summary.grid_collisions, 0, "{policy} on 64a-{k}");
            validate_episode(&sim, &inst.agents.starts, GoalRule::NotRequired)
                .unwrap_or_else(|e| panic!("{policy} on 64a-{k}: {e}"));
        }
    }
}

#[test]
fn planners_are_identical_for_any_thread_count_and_depend_on_the_seed() {
    let inst = dcc_instance(&shipped_set("dcc-testset"), 32, 0);
    for policy in ["Pibt()", "Lacam()"] {
        let hash = |threads: usize, seed: u64| {
            let mut s = scene(&inst, policy, 256);
            s.seed = seed;
            let mut sim = panofleet::testkit::build(s, threads).unwrap();
            sim.run_to_end();
            sim.world_hash()
        };
        assert_eq!(hash(1, 0), hash(2, 0), "{policy}");
        assert_ne!(
            hash(1, 0),
            hash(1, 1),
            "{policy}: the seed changes tie-breaks"
        );
    }
}

#[test]
fn lacam_settings_errors_name_the_field_and_the_fix() {
    let inst = instance(&CORRIDOR, &[((0, 0), (0, 4)), ((0, 4), (0, 0))]);
    for (policy, needle) in [
        ("Lacam(iterations: 0)", "iterations must be at least 1"),
        ("Lacam(time_limit: -1.0)", "time_limit must be a positive"),
        ("Lacam(lns_group: 0)", "lns_group must be at least 1"),
        ("Lacam(budget: 5)", "bad Lacam settings"),
        ("Pibt(swap: 3)", "bad Pibt settings"),
    ] {
        let err = panofleet::testkit::build(scene(&inst, policy, 8), 1)
            .err()
            .unwrap_or_else(|| panic!("{policy} should be refused"))
            .to_string();
        assert!(err.contains(needle), "{policy}: {err}");
        assert!(err.contains("policy"), "{policy}: {err}");
    }
    // A wall-clock cap is accepted without `Some(…)`.
    solve_and_check(&inst, "Lacam(time_limit: 5.0)", 64);
}

/// Lifelong goals: the goal of agent 0 moves after a few ticks (as a fleet manager hands out
/// the next task); the policy must take it there, without collisions.
fn follow_a_moved_goal(policy: &str) -> Sim {
    let rows = ["......", "..@@..", "......", "..@...", "......", "......"];
    let inst = instance(
        &rows,
        &[((0, 0), (5, 5)), ((5, 0), (0, 5)), ((2, 2), (2, 3))],
    );
    let mut sim = panofleet::testkit::build(scene(&inst, policy, 64), 1).unwrap();
    assert_eq!(sim.run(3), 3);
    let moved = Cell::new(0, 1);
    let agent = sim.resource::<AgentIndex>().entities[0];
    sim.world_mut().get_mut::<Goal>(agent).unwrap().0 = moved;
    sim.run_to_end();
    let summary = summarize(&mut sim);
    assert!(summary.solved, "{policy}: not solved after the goal moved");
    assert_eq!(summary.grid_collisions, 0, "{policy}: a move was reverted");
    let index = sim.resource::<AgentIndex>();
    assert_eq!(
        index.positions[0], moved,
        "{policy}: agent 0 at its new goal"
    );
    assert_eq!(index.goals[0], moved);
    sim
}

#[test]
fn pibt_follows_a_goal_changed_mid_episode() {
    follow_a_moved_goal("Pibt()");
    follow_a_moved_goal("Pibt(swap: true)");
}

#[test]
fn lacam_replans_from_where_the_agents_stand_when_a_goal_changes() {
    let sim = follow_a_moved_goal("Lacam()");
    let report = sim.resource::<LacamReport>();
    assert_eq!(report.goal_replans, 1, "{report:?}");
    assert_eq!(report.replans, 1, "only the goal change made it plan again");
    assert!(report.solved);
}

/// A lifelong scene (`goals: Lifelong`, `end: TickBudget`) on a warehouse-like room.
fn lifelong_scene(policy: &str) -> String {
    format!(
        "Scene(seed: 5, map: Ascii([\"..........\", \".@@..@@...\", \"..........\", \".@@..@@...\", \"..........\"]), \
         agents: Random(6), fov: 3, policy: {policy}, max_steps: 120, end: TickBudget, goals: Lifelong, \
         physics: (enabled: false))"
    )
}

#[test]
fn lifelong_goals_keep_every_agent_busy_and_are_the_same_each_run() {
    for policy in ["Pibt(swap: true)", "Lacam()"] {
        let run = || {
            let mut sim = panofleet::testkit::from_ron(&lifelong_scene(policy)).unwrap();
            assert_eq!(sim.run_to_end(), 120, "{policy}: the budget is run whole");
            let reached: Vec<u32> = sim.agents().iter().map(|a| a.stats.goals_reached).collect();
            (reached, sim.world_hash())
        };
        let (reached, hash) = run();
        // 6 agents on a 5 × 10 room for 120 ticks: every agent reaches several goals.
        assert!(reached.iter().all(|r| *r >= 3), "{policy}: {reached:?}");
        assert_eq!(run().1, hash, "{policy}: same scene and seed, same world");
    }
    // Each new goal is a free cell other than the one the agent stands on.
    let mut sim = panofleet::testkit::from_ron(&lifelong_scene("Pibt(swap: true)")).unwrap();
    for _ in 0..60 {
        sim.tick();
        let map = sim.resource::<OccupancyGrid>().map.clone();
        for a in sim.agents() {
            assert!(map.is_free(a.goal), "goal {:?} is blocked", a.goal);
        }
    }
}

#[test]
fn lifelong_goals_need_a_tick_budget_and_no_mission() {
    let text = lifelong_scene("Pibt()").replace("end: TickBudget, ", "");
    let err = Scene::from_ron(&text, None).unwrap_err().to_string();
    assert!(
        err.contains("goals") && err.contains("end: TickBudget"),
        "{err}"
    );
}
