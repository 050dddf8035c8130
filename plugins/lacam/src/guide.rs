//! The DCC network as LaCAM's guide (`Lacam(guide: Dcc)`): the configuration generator of
//! every new search node is CS-PIBT over the network's action preferences at that node
//! (Veerapaneni et al., "Improving Learnt Local MAPF Policies with Heuristic Search", ICAPS
//! 2024, §LaCAM with a learnt policy), so the search keeps LaCAM's completeness and LaCAM*'s
//! refinement while its first solution follows the network.
//!
//! How the network is queried inside the search (deterministic, like the rest of the search):
//! - once per new high-level node, from that node's configuration: observations built as the
//!   Sense stage builds them (same field of view, boundary and goal distance tables), the
//!   decision causal unit, both message rounds, the Q-head;
//! - the recurrent state carried along the search tree: a node's GRU input state is the
//!   output state of the query at the node it was created from (zeros at the root, as at an
//!   episode's start), and each agent's last action is its move from that node; states are
//!   kept per guided node (agents × 256 floats) and counted in the search's memory cap;
//! - the Q-values become action orders as in `Dcc(shield: Pibt)` (moves into obstacles last,
//!   sorted or sampled from the seeded stream `"lacam.guide"`), then cell rankings;
//! - the cost: one network step per new node, so the guide has a node budget (`nodes`);
//!   nodes past it are ranked by distance (plain LaCAM) and the search stays complete;
//! - `patience: k` (off by default): each agent's progress is carried along the tree like the
//!   GRU state (the closest it has come to its goal, and the steps since); an agent that has
//!   not come closer for k steps is ranked by distance, as plain LaCAM ranks it, so that a
//!   network that holds an agent in place does not lengthen the first solution by waiting.

use std::sync::Arc;

use bevy_ecs::entity::Entity;
use panofleet_dcc::architecture::HIDDEN;
use panofleet_dcc::network::{DccBuffers, DccNetwork, StepInput};
use panofleet_engine::prelude::*;
use panofleet_engine::rng::{StreamRng, stream};
use panofleet_pibt::shield::{
    ActionOrdering, action_cell, distance_ranking, order_actions, patience_step,
};
use panofleet_pibt::{CellRanking, GridGraph, NONE};
use panofleet_systems::communication::CommunicationScope;
use panofleet_systems::observation::{Observations, fill_observations};

use crate::GuideSettings;
use crate::search::NodeGuide;

/// What a guide did in one search.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GuideCounts {
    /// Network queries (one per guided node).
    pub queries: u64,
    /// Request-reply pairs the queries' decision causal units chose, summed.
    pub pairs: u64,
    /// Agent rankings by distance because the agent ran out of patience.
    pub impatient: u64,
}

/// The DCC network ranking new LaCAM nodes (see the module header).
pub struct DccGuide<'a> {
    network: &'a DccNetwork,
    graph: &'a GridGraph,
    map: &'a GridMap,
    grid_version: u64,
    boundary: Boundary,
    goals: Vec<Cell>,
    tables: &'a [Arc<DistanceTable>],
    ordering: ActionOrdering,
    budget: u64,
    patience: Option<u32>,
    rng: StreamRng,
    parallelism: Parallelism,
    observations: Observations,
    buffers: DccBuffers,
    index: AgentIndex,
    last_actions: Vec<Option<Action>>,
    /// Output GRU states by guided node id (`node_slot`), agents × 256 each.
    hidden: Vec<f32>,
    /// Per guided node (same slots as `hidden`), per agent: the closest distance to its goal
    /// along the path to the node, and the steps since it was reached (`patience` only).
    progress: Vec<(u32, u32)>,
    node_slot: Vec<u32>,
    zeros: Vec<f32>,
    counts: GuideCounts,
}

impl<'a> DccGuide<'a> {
    /// A guide for the agents whose goals are `goals` (cell indices of `graph`) on `map`
    /// (version `grid_version`, observations with `boundary` outside it), with their
    /// distance tables; the weights' ordering, query budget (`nodes`) and patience from
    /// `settings`; sampling from stream `"lacam.guide"` of `seed`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        network: &'a DccNetwork,
        graph: &'a GridGraph,
        map: &'a GridMap,
        grid_version: u64,
        boundary: Boundary,
        goals: &[u32],
        tables: &'a [Arc<DistanceTable>],
        settings: &GuideSettings,
        seed: u64,
    ) -> Self {
        let n = goals.len();
        Self {
            network,
            graph,
            map,
            grid_version,
            boundary,
            goals: goals.iter().map(|&g| graph.cell(g)).collect(),
            tables,
            ordering: settings.ordering,
            budget: settings.nodes,
            patience: settings.patience,
            rng: stream(seed, "lacam.guide", 0),
            parallelism: Parallelism::serial(),
            observations: Observations::default(),
            buffers: DccBuffers::default(),
            index: AgentIndex {
                entities: vec![Entity::PLACEHOLDER; n],
                positions: Vec::with_capacity(n),
                goals: Vec::new(),
                cell_agent: vec![AgentIndex::NONE; map.len()],
            },
            last_actions: vec![None; n],
            hidden: Vec::new(),
            progress: Vec::new(),
            node_slot: Vec::new(),
            zeros: vec![0.0; n * HIDDEN],
            counts: GuideCounts::default(),
        }
    }

    /// Queries and pairs so far.
    pub fn counts(&self) -> GuideCounts {
        self.counts
    }
}

impl NodeGuide for DccGuide<'_> {
    fn active(&self) -> bool {
        self.counts.queries < self.budget
    }

    fn memory_bytes(&self) -> u64 {
        (self.hidden.len() * std::mem::size_of::<f32>()
            + self.progress.len() * std::mem::size_of::<(u32, u32)>()) as u64
    }

    fn rank(
        &mut self,
        node: u32,
        config: &[u32],
        parent: Option<(u32, &[u32])>,
        out: &mut [CellRanking],
    ) -> bool {
        let n = config.len();
        let graph = self.graph;
        // The agent index of this configuration (cells of the last query cleared first).
        for p in &self.index.positions {
            self.index.cell_agent[self.map.index(*p)] = AgentIndex::NONE;
        }
        self.index.positions.clear();
        self.index
            .positions
            .extend(config.iter().map(|&v| graph.cell(v)));
        for (i, p) in self.index.positions.iter().enumerate() {
            self.index.cell_agent[self.map.index(*p)] = i as u32;
        }
        self.index.goals.clone_from(&self.goals);
        fill_observations(
            self.network.architecture().fov,
            self.boundary,
            self.map,
            self.grid_version,
            &self.index,
            self.tables,
            true,
            &self.parallelism,
            &mut self.observations,
        );
        // Recurrent state, progress and last actions from the node this one was created from.
        let parent_slot = parent
            .and_then(|(p, _)| self.node_slot.get(p as usize).copied())
            .filter(|&slot| slot != NONE)
            .map(|slot| slot as usize);
        let hidden_in: &[f32] = match parent {
            Some((_, parent_config)) => {
                for (i, a) in self.last_actions.iter_mut().enumerate() {
                    *a = graph
                        .cell(parent_config[i])
                        .action_to(graph.cell(config[i]));
                }
                match parent_slot {
                    Some(slot) => &self.hidden[slot * n * HIDDEN..(slot + 1) * n * HIDDEN],
                    None => &self.zeros,
                }
            }
            None => {
                self.last_actions.fill(None);
                &self.zeros
            }
        };
        let input = StepInput {
            observations: &self.observations.data,
            positions: &self.index.positions,
            neighbour_offsets: &self.observations.offsets,
            neighbours: &self.observations.neighbours,
            last_actions: &self.last_actions,
            hidden: hidden_in,
        };
        self.network.step(
            &input,
            CommunicationScope::Causal,
            &self.parallelism,
            &mut self.buffers,
        );
        self.counts.queries += 1;
        self.counts.pairs += self.buffers.pairs.len() as u64;
        // Keep this node's output state for the nodes created from it.
        if self.node_slot.len() <= node as usize {
            self.node_slot.resize(node as usize + 1, NONE);
        }
        // This node's slot in `hidden` (and `progress`).
        let here = self.hidden.len() / (n * HIDDEN).max(1);
        self.node_slot[node as usize] = here as u32;
        self.hidden.extend_from_slice(&self.buffers.hidden);
        if self.patience.is_some() {
            for (i, &v) in config.iter().enumerate() {
                let d = self.tables[i].as_slice()[v as usize];
                let before = parent_slot.map_or((u32::MAX, 0), |s| self.progress[s * n + i]);
                self.progress.push(patience_step(before, d));
            }
        }
        for (i, ranking) in out.iter_mut().enumerate() {
            let v = config[i];
            let impatient = self
                .patience
                .is_some_and(|k| self.progress[here * n + i].1 >= k);
            if impatient {
                let (index, map) = (&self.index, self.map);
                *ranking = distance_ranking(
                    graph,
                    v,
                    self.tables[i].as_slice(),
                    |u| index.cell_agent[map.index(graph.cell(u))] != AgentIndex::NONE,
                    &mut self.rng,
                );
                self.counts.impatient += 1;
                continue;
            }
            let mut cells = [NONE; 5];
            let mut valid = [false; 5];
            for (a, c) in cells.iter_mut().enumerate() {
                *c = action_cell(graph, v, Action::from_index(a).expect("five actions"));
                valid[a] = *c != NONE;
            }
            let order = order_actions(
                &self.buffers.q[i * 5..i * 5 + 5],
                &valid,
                self.ordering,
                &mut self.rng,
            );
            *ranking = [NONE; 5];
            let mut len = 0;
            for a in order {
                if cells[a as usize] != NONE {
                    ranking[len] = cells[a as usize];
                    len += 1;
                }
            }
        }
        true
    }
}
