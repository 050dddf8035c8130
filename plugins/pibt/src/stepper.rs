//! PIBT as an online planner, one configuration per tick (Okumura et al., AIJ 2022, §3):
//! each agent's priority is a fixed seeded fraction ε_i plus the ticks since it last stood on
//! its goal (reset to ε_i on the goal), agents decide in priority order through the
//! [`ConfigGenerator`].

use std::sync::Arc;

use panofleet_engine::prelude::{
    Action, Actions, AgentIndex, Cell, DistanceTable, GoalDistances, GridMap, OccupancyGrid,
};
use panofleet_engine::rng::stream;
use rand::Rng;

use crate::generator::{AgentStreams, ConfigGenerator, PlanningProblem};
use crate::graph::GridGraph;

/// The priority order after one step, in O(n): every agent off its goal gains one tick, so
/// those keep their relative order and come first; agents on their goal fall back to their
/// tie-break alone (`by_tiebreak`: all agents, highest tie-break first) and come last.
///
/// This is exactly the order of sorting by (ticks away from the goal, tie-break), highest
/// first, when `previous` was.
pub fn advance_order(
    previous: &[u32],
    config: &[u32],
    goals: &[u32],
    by_tiebreak: &[u32],
    out: &mut Vec<u32>,
) {
    out.clear();
    out.extend(
        previous
            .iter()
            .copied()
            .filter(|&i| config[i as usize] != goals[i as usize]),
    );
    out.extend(
        by_tiebreak
            .iter()
            .copied()
            .filter(|&i| config[i as usize] == goals[i as usize]),
    );
}

/// Per-tick PIBT: priorities, tie-break streams and the generator's buffers.
#[derive(Clone, Debug)]
pub struct PibtStepper {
    graph: Option<(u64, GridGraph)>,
    generator: ConfigGenerator,
    ties: AgentStreams,
    /// Agents by ε_i, highest first (the order among agents with equal ticks away).
    by_epsilon: Vec<u32>,
    order: Vec<u32>,
    scratch_order: Vec<u32>,
    from: Vec<u32>,
    goals: Vec<u32>,
    next: Vec<u32>,
}

impl PibtStepper {
    /// A stepper for `agents` agents; streams `pibt.priority` and `pibt.tiebreak` of `seed`.
    pub fn new(agents: usize, seed: u64, swap: bool) -> Self {
        let epsilon: Vec<u32> = (0..agents)
            .map(|i| stream(seed, "pibt.priority", i as u64).next_u32())
            .collect();
        let mut by_epsilon: Vec<u32> = (0..agents as u32).collect();
        by_epsilon.sort_by(|&a, &b| {
            epsilon[b as usize]
                .cmp(&epsilon[a as usize])
                .then(a.cmp(&b))
        });
        Self {
            graph: None,
            generator: ConfigGenerator::new(swap),
            ties: AgentStreams(
                (0..agents)
                    .map(|i| stream(seed, "pibt.tiebreak", i as u64))
                    .collect(),
            ),
            by_epsilon: by_epsilon.clone(),
            order: by_epsilon,
            scratch_order: Vec::with_capacity(agents),
            from: Vec::new(),
            goals: Vec::new(),
            next: vec![0; agents],
        }
    }

    /// The graph for `map` at `version`, rebuilt when the version changes.
    fn graph_for(&mut self, map: &GridMap, version: u64) {
        if self.graph.as_ref().is_none_or(|(v, _)| *v != version) {
            self.graph = Some((version, GridGraph::new(map)));
        }
    }

    /// The agents from highest to lowest priority, as of the last [`PibtStepper::step`].
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    /// One tick on the world's resources: the agents of `index` on `grid`, their goal
    /// distance tables, the joint action into `actions`.
    pub fn step_world(
        &mut self,
        index: &AgentIndex,
        grid: &OccupancyGrid,
        distances: &GoalDistances,
        actions: &mut Actions,
    ) {
        self.step(
            &grid.map,
            grid.version,
            &index.positions,
            &index.goals,
            &distances.tables,
            &mut actions.0,
        );
    }

    /// One tick: updates priorities from `positions` and writes each agent's action. The
    /// joint action has no vertex or swap conflict. `version` identifies `map` (the occupancy
    /// grid's version); `tables[i]` is agent i's distance table to `goals[i]`.
    pub fn step(
        &mut self,
        map: &GridMap,
        version: u64,
        positions: &[Cell],
        goals: &[Cell],
        tables: &[Arc<DistanceTable>],
        actions: &mut [Action],
    ) {
        let n = positions.len();
        self.graph_for(map, version);
        let graph = &self.graph.as_ref().expect("built above").1;
        self.from.clear();
        self.from.extend(positions.iter().map(|c| graph.index(*c)));
        self.goals.clear();
        self.goals.extend(goals.iter().map(|c| graph.index(*c)));
        advance_order(
            &self.order,
            &self.from,
            &self.goals,
            &self.by_epsilon,
            &mut self.scratch_order,
        );
        std::mem::swap(&mut self.order, &mut self.scratch_order);
        let distances: Vec<&[u32]> = tables.iter().map(|t| t.as_slice()).collect();
        let problem = PlanningProblem {
            graph,
            distances: &distances,
            goals: &self.goals,
        };
        let ok = self.generator.generate(
            &problem,
            &self.from,
            &self.order,
            &[],
            &mut self.ties,
            &mut self.next,
        );
        debug_assert!(ok, "PIBT without constraints always succeeds");
        for i in 0..n {
            actions[i] = if ok {
                positions[i]
                    .action_to(graph.cell(self.next[i]))
                    .unwrap_or(Action::Stay)
            } else {
                Action::Stay
            };
        }
    }
}
