//! Record stage: per-episode metrics (solved, agents on goal, steps, sum of costs, makespan,
//! lower bound, communications, collisions, policy time), the trajectory log, and the
//! independent plan validator ([`validation`]). Summaries over many episodes (r' = r / t̄,
//! thesis eq. 2.6) are the bench's, in `panofleet-lab`.

mod trajectory;
pub mod validation;

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;
use serde::{Deserialize, Serialize};

pub use trajectory::{TrajectoryLog, TrajectoryStep, record_trajectory};

use crate::communication::CommunicationLog;

/// The sum over agents of the shortest-path distance from start to goal (a lower bound on
/// the sum of costs), computed once at build.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SocLowerBound(pub u64);

/// What a collision shield — a planner between a learnt policy and the grid that turns the
/// policy's preferences into a conflict-free joint action (CS-PIBT in `Dcc(shield: Pibt)`) —
/// did in the episode. The policy inserts and writes it; [`summarize`] reads it when present.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct ShieldStats {
    /// Agent decisions shielded (agents × ticks).
    pub decisions: u64,
    /// Decisions in which the joint action differs from the policy's first choice.
    pub overrides: u64,
    /// Decisions the shield ranked by its own heuristic instead of the policy's preferences
    /// (CS-PIBT's `patience`).
    pub impatient: u64,
    /// Wall time spent in the shield (ordering + PIBT), in total. Not deterministic.
    pub time: std::time::Duration,
    /// Ticks shielded.
    pub ticks: u64,
}

/// Metrics and the trajectory log.
///
/// | system | responsibility |
/// |---|---|
/// | `record_trajectory` | append the tick to [`TrajectoryLog`] when one is present |
#[derive(Default)]
pub struct MetricsPlugin;

impl Plugin for MetricsPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        // The goal distance tables are already built (the Sync indexes are filled before
        // plugins build); the bound is the sum of the starts' distances.
        let starts = &sim.instance().agents.starts;
        let tables = &sim.world().resource::<GoalDistances>().tables;
        let mut lb = 0u64;
        for (i, (s, t)) in starts.iter().zip(tables).enumerate() {
            // Never a sentinel in a record: a goal the obstacles cut off is an error here
            // (scene files are refused at load; this catches worlds changed in code).
            let d = t.get(*s);
            if d == UNREACHABLE {
                return Err(SimError::Plugin {
                    plugin: "MetricsPlugin".into(),
                    message: format!(
                        "agent {i} cannot reach its goal from its start {s}: the obstacles cut it off; move the goal or the obstacles"
                    ),
                });
            }
            lb += d as u64;
        }
        sim.insert_resource(SocLowerBound(lb));
        sim.insert_resource(CommunicationLog::default());
        sim.add_systems(
            SimSystems::Record,
            trajectory::record_trajectory.run_if(resource_exists::<TrajectoryLog>),
        );
        Ok(())
    }

    fn name(&self) -> &str {
        "MetricsPlugin"
    }
}

/// The metrics of an episode (so far).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// All agents on their goals at once.
    pub solved: bool,
    /// Number of agents.
    pub agents: usize,
    /// Agents on their goals now.
    pub agents_at_goal: usize,
    /// Fraction of agents on their goals (the thesis's success rate).
    pub success_rate: f64,
    /// Ticks run.
    pub steps: u32,
    /// Σ over agents of the tick after which it stayed on its goal (`steps` for agents not
    /// on their goal).
    pub sum_of_costs: u64,
    /// Largest such tick.
    pub makespan: u32,
    /// Σ of shortest-path distances.
    pub soc_lower_bound: u64,
    /// Request-reply pairs over the episode.
    pub comm_pairs: u64,
    /// Goals reached over the episode, summed over agents (arrivals; with lifelong goals,
    /// the fleet's throughput; left out of records when 0, so lines written before it
    /// existed read and write as they were).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub goals_reached: u64,
    /// Moves reverted by the grid rules.
    pub grid_collisions: u64,
    /// Body contacts found by the physics check.
    pub physical_collisions: u64,
    /// Mean wall time of the policy stages (Talk + Decide) per tick, microseconds.
    pub step_time_us: f64,
    /// Agent decisions that went through a collision shield ([`ShieldStats`]; 0 without one).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub shield_decisions: u64,
    /// Of those, the decisions the shield changed from the policy's first choice.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub shield_overrides: u64,
    /// Of those, the decisions ranked by the shield's heuristic, not the policy
    /// ([`ShieldStats::impatient`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub shield_impatient: u64,
    /// Mean wall time of the shield per tick, microseconds (part of `step_time_us`).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub shield_time_us: f64,
}

/// Shield fields are left out of records of unshielded policies (their lines read and write
/// as before the fields existed).
fn is_zero(v: &u64) -> bool {
    *v == 0
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

impl EpisodeSummary {
    /// Sum of costs over its lower bound (1.0 when the bound is 0).
    pub fn soc_ratio(&self) -> f64 {
        if self.soc_lower_bound == 0 {
            1.0
        } else {
            self.sum_of_costs as f64 / self.soc_lower_bound as f64
        }
    }
}

/// Computes the summary of the episode in `sim`.
pub fn summarize(sim: &mut Sim) -> EpisodeSummary {
    let ep = sim.episode();
    let agents = sim.agents();
    let n = agents.len();
    let mut soc = 0u64;
    let mut makespan = 0u32;
    let mut at_goal = 0;
    let mut grid_collisions = 0u64;
    let mut physical = 0u64;
    for a in &agents {
        let cost = match a.stats.arrived_at {
            Some(t) => {
                at_goal += 1;
                t
            }
            None => ep.tick,
        };
        soc += cost as u64;
        makespan = makespan.max(cost);
        grid_collisions += a.stats.grid_collisions as u64;
        physical += a.stats.physical_collisions as u64;
    }
    let timing = *sim.resource::<PolicyTiming>();
    let shield = sim
        .world()
        .get_resource::<ShieldStats>()
        .copied()
        .unwrap_or_default();
    EpisodeSummary {
        solved: ep.solved || (n > 0 && at_goal == n),
        agents: n,
        agents_at_goal: at_goal,
        success_rate: if n == 0 {
            0.0
        } else {
            at_goal as f64 / n as f64
        },
        steps: ep.tick,
        sum_of_costs: soc,
        makespan,
        soc_lower_bound: sim
            .world()
            .get_resource::<SocLowerBound>()
            .map_or(0, |b| b.0),
        comm_pairs: sim
            .world()
            .get_resource::<CommunicationLog>()
            .map_or(0, |c| c.total_pairs),
        goals_reached: agents.iter().map(|a| a.stats.goals_reached as u64).sum(),
        grid_collisions,
        physical_collisions: physical,
        step_time_us: timing.mean().as_secs_f64() * 1e6,
        shield_decisions: shield.decisions,
        shield_overrides: shield.overrides,
        shield_impatient: shield.impatient,
        shield_time_us: if shield.ticks == 0 {
            0.0
        } else {
            shield.time.as_secs_f64() * 1e6 / shield.ticks as f64
        },
    }
}
