//! The trajectory log: cells, actions and rewards of every agent at every tick, written as
//! JSON lines by `panofleet run --record`.

use std::io::Write;

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;
use serde::Serialize;

/// One tick of the log.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TrajectoryStep {
    /// Tick number (1-based: the state after tick `t`).
    pub tick: u32,
    /// (row, col) of each agent after the tick.
    pub positions: Vec<(i32, i32)>,
    /// Action index of each agent (0 up, 1 down, 2 left, 3 right, 4 stay).
    pub actions: Vec<u8>,
    /// Reward of each agent.
    pub rewards: Vec<f32>,
    /// Continuous pose (x, y metres, heading radians) of each agent after the tick.
    pub poses: Vec<(f32, f32, f32)>,
    /// Whether the episode ended with this tick.
    pub done: bool,
}

/// Collected ticks; insert it as a resource to turn recording on.
#[derive(Resource, Clone, Debug, Default)]
pub struct TrajectoryLog {
    /// Ticks in order.
    pub steps: Vec<TrajectoryStep>,
}

impl TrajectoryLog {
    /// Writes a header line (map, starts, goals) and one line per tick.
    pub fn write_jsonl(
        &self,
        out: &mut dyn Write,
        map: &GridMap,
        starts: &[Cell],
        goals: &[Cell],
    ) -> std::io::Result<()> {
        #[derive(Serialize)]
        struct Header<'a> {
            format: &'a str,
            map: Vec<String>,
            starts: Vec<(i32, i32)>,
            goals: Vec<(i32, i32)>,
        }
        let header = Header {
            format: "panofleet trajectory v1",
            map: map.to_ascii(),
            starts: starts.iter().map(|c| (c.row, c.col)).collect(),
            goals: goals.iter().map(|c| (c.row, c.col)).collect(),
        };
        serde_json::to_writer(&mut *out, &header)?;
        out.write_all(b"\n")?;
        for s in &self.steps {
            serde_json::to_writer(&mut *out, s)?;
            out.write_all(b"\n")?;
        }
        Ok(())
    }
}

/// Record: appends the tick (positions, poses, actions, rewards, reverts) to [`TrajectoryLog`].
pub fn record_trajectory(
    state: Res<EpisodeState>,
    outcome: Res<StepOutcome>,
    actions: Res<Actions>,
    agents: Query<(&AgentId, &GridPos, &Pose)>,
    mut log: ResMut<TrajectoryLog>,
) {
    let n = actions.0.len();
    let mut positions = vec![(0, 0); n];
    let mut poses = vec![(0.0, 0.0, 0.0); n];
    for (id, p, pose) in &agents {
        positions[id.0 as usize] = (p.0.row, p.0.col);
        poses[id.0 as usize] = (pose.position.x, pose.position.y, pose.heading);
    }
    log.steps.push(TrajectoryStep {
        tick: state.tick,
        positions,
        actions: actions.0.iter().map(|a| *a as u8).collect(),
        rewards: outcome.rewards.clone(),
        poses,
        done: state.done,
    });
}
