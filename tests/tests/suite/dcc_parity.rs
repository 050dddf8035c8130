//! The DCC network reproduces the reference on every trace in `golden/dcc` — the subset in
//! tests/data, and the full set in ../shared when it is there (a new trace file is a new
//! case): teacher-forced at every step — the trace's observations, positions,
//! last actions and hidden state in — Q-values within 1e-4, communication masks and actions
//! identical; and free-running through the engine from the start, the same trajectory and
//! rewards.

use std::path::Path;

use panofleet::dcc::{Counterfactuals, DccBuffers, DccNetwork, DccWeights, StepInput};
use panofleet::prelude::*;
use panofleet::systems::communication::{CommunicationLog, CommunicationScope};
use panofleet_tests::*;

const FOV: Fov = Fov::DEFAULT;
const CELLS: usize = 81;

struct Trace {
    file: std::path::PathBuf,
    json: serde_json::Value,
    weights: std::path::PathBuf,
}

fn traces(dir: &Path) -> Vec<Trace> {
    let files = files_with_extension(dir, "json");
    assert!(!files.is_empty(), "no traces in {}", dir.display());
    files
        .into_iter()
        .map(|file| {
            let json = read_json(&file);
            let weights = dir.join(json["weights"].as_str().expect("trace names its weights"));
            Trace {
                file,
                json,
                weights,
            }
        })
        .collect()
}

fn observations(step: &serde_json::Value) -> Vec<u8> {
    let mut out = Vec::new();
    for agent in step["obs"].as_array().unwrap() {
        for channel in agent.as_array().unwrap() {
            out.extend(channel.as_str().unwrap().bytes().map(|b| b - b'0'));
        }
    }
    out
}

fn floats(v: &serde_json::Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|row| {
            row.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
        })
        .collect()
}

/// Neighbour lists as the observation builder makes them: agents in the window, ascending ids.
fn neighbour_lists(positions: &[Cell], radius: i32) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32];
    let mut neighbours = Vec::new();
    for (i, p) in positions.iter().enumerate() {
        for (j, q) in positions.iter().enumerate() {
            if i != j && (q.row - p.row).abs() <= radius && (q.col - p.col).abs() <= radius {
                neighbours.push(j as u32);
            }
        }
        offsets.push(neighbours.len() as u32);
    }
    (offsets, neighbours)
}

fn mask_pairs(step: &serde_json::Value) -> Vec<(u32, u32)> {
    let mut pairs = Vec::new();
    for (i, row) in step["comm_mask"].as_array().unwrap().iter().enumerate() {
        for (j, v) in row.as_array().unwrap().iter().enumerate() {
            if v.as_u64().unwrap() != 0 {
                pairs.push((i as u32, j as u32));
            }
        }
    }
    pairs
}

#[test]
fn dcc_teacher_forced_q_values_masks_and_actions_match_every_golden_step_of_the_shipped_subset() {
    teacher_forced(&shipped_set("golden/dcc"));
}

#[test]
#[cfg_attr(
    not(shared_data),
    ignore = "needs the full reference data (../shared or $PANOFLEET_SHARED when the tests were built); the shipped subset ran instead"
)]
fn dcc_teacher_forced_q_values_masks_and_actions_match_every_golden_step_of_the_full_set() {
    teacher_forced(&full_set("golden/dcc"));
}

/// Every trace in `dir`, teacher-forced, with both counterfactual encodings.
fn teacher_forced(dir: &Path) {
    for trace in traces(dir) {
        let name = trace.file.display();
        let weights = DccWeights::load(&trace.weights, FOV).unwrap_or_else(|e| panic!("{e}"));
        for mode in [Counterfactuals::Delta, Counterfactuals::Full] {
            let mut net = DccNetwork::new(&weights).unwrap();
            net.set_counterfactuals(mode);
            let name = format!("{name} ({mode:?} counterfactuals)");
            let mut buffers = DccBuffers::default();
            let steps = trace.json["steps"].as_array().unwrap();
            let mut worst_q = 0.0f32;
            let mut worst_h = 0.0f32;
            for (t, step) in steps.iter().enumerate() {
                let positions = cells(&step["positions"]);
                let n = positions.len();
                let obs = observations(step);
                assert_eq!(
                    obs.len(),
                    n * 6 * CELLS,
                    "{name}: step {t} observation size"
                );
                let last: Vec<Option<Action>> = step["last_action"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|a| a.as_u64().map(|a| Action::from_index(a as usize).unwrap()))
                    .collect();
                let hidden = if step["hidden_in"].is_null() {
                    vec![0.0; n * 256]
                } else {
                    floats(&step["hidden_in"])
                };
                let (offsets, neighbours) = neighbour_lists(&positions, 4);
                let input = StepInput {
                    observations: &obs,
                    positions: &positions,
                    neighbour_offsets: &offsets,
                    neighbours: &neighbours,
                    last_actions: &last,
                    hidden: &hidden,
                };
                net.step(
                    &input,
                    CommunicationScope::Causal,
                    &Parallelism::serial(),
                    &mut buffers,
                );
                assert_eq!(
                    buffers.pairs,
                    mask_pairs(step),
                    "{name}: communication mask at step {t}"
                );
                let want_q = floats(&step["q_values"]);
                for (k, (a, b)) in buffers.q.iter().zip(&want_q).enumerate() {
                    let d = (a - b).abs();
                    worst_q = worst_q.max(d);
                    assert!(
                        d <= 1e-4,
                        "{name}: step {t} agent {} Q[{}] = {a}, reference {b}",
                        k / 5,
                        k % 5
                    );
                }
                let want_h = floats(&step["hidden_out"]);
                for (a, b) in buffers.hidden.iter().zip(&want_h) {
                    worst_h = worst_h.max((a - b).abs());
                }
                let want_actions: Vec<u8> = actions(&step["actions"])
                    .iter()
                    .map(|a| a.index() as u8)
                    .collect();
                assert_eq!(buffers.greedy, want_actions, "{name}: actions at step {t}");
            }
            assert!(worst_h <= 1e-4, "{name}: hidden state differs by {worst_h}");
            eprintln!(
                "{name}: {} steps, max |ΔQ| = {worst_q:.2e}, max |Δh| = {worst_h:.2e}",
                steps.len()
            );
        }
    }
}

#[test]
fn dcc_free_running_episode_follows_the_golden_trajectory_and_rewards_of_the_shipped_subset() {
    free_running(&shipped_set("golden/dcc"));
}

#[test]
#[cfg_attr(
    not(shared_data),
    ignore = "needs the full reference data (../shared or $PANOFLEET_SHARED when the tests were built); the shipped subset ran instead"
)]
fn dcc_free_running_episode_follows_the_golden_trajectory_and_rewards_of_the_full_set() {
    free_running(&full_set("golden/dcc"));
}

/// Every trace in `dir` played by the engine from its start.
fn free_running(dir: &Path) {
    for trace in traces(dir) {
        let name = trace.file.display();
        let steps = trace.json["steps"].as_array().unwrap();
        let mut scene = scene_for_trace(&trace.json, FOV, Boundary::Free);
        scene.policy = PolicySpec::parse(&format!(
            "Dcc(weights: {:?}, fov: 9)",
            path_str(&trace.weights)
        ))
        .unwrap();
        let mut sim = Sim::builder(scene)
            .add_plugins(DefaultPlugins)
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        let mut pairs = 0u64;
        for (t, step) in steps.iter().enumerate() {
            let pos: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
            assert_eq!(
                pos,
                cells(&step["positions"]),
                "{name}: positions at step {t}"
            );
            assert!(sim.tick(), "{name}: episode ended early at step {t}");
            let want = rewards(&step["rewards"]);
            assert_eq!(
                sim.resource::<StepOutcome>().rewards,
                want,
                "{name}: rewards of step {t}"
            );
            let chosen: Vec<Action> = sim
                .agents()
                .iter()
                .map(|a| a.last_action.unwrap())
                .collect();
            assert_eq!(
                chosen,
                actions(&step["actions"]),
                "{name}: actions of step {t}"
            );
            let log = sim.resource::<CommunicationLog>();
            assert_eq!(
                log.last_tick,
                mask_pairs(step),
                "{name}: communication at step {t}"
            );
            pairs += log.last_tick.len() as u64;
        }
        assert_eq!(sim.resource::<CommunicationLog>().total_pairs, pairs);
    }
}

fn path_str(p: &Path) -> String {
    p.to_str().expect("UTF-8 path").to_string()
}
