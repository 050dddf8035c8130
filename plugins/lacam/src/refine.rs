//! Iterative refinement of a solution by large neighbourhood search (Li et al., "Anytime
//! Multi-Agent Path Finding via Large Neighborhood Search", IJCAI 2021; Okumura et al.,
//! "Iterative Refinement for Real-Time Multi-Robot Path Planning", IROS 2021; the refinement
//! stage of Okumura, "Engineering LaCAM*", AAMAS 2024): repeatedly take a small group of
//! agents, replan their paths one by one with space-time A* around everyone else's paths, and
//! keep the new paths when the group's sum of costs goes down. Sum of costs never increases.
//!
//! Paths live in a dense space-time reservation table (`horizon × cells` agent ids) so that
//! every conflict check is one array read.

use std::time::Instant;

use panofleet_engine::rng::StreamRng;
use panofleet_pibt::{NONE, PlanningProblem};
use rand::RngExt;

use crate::plan::Plan;

/// Limits of the refinement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RefineConfig {
    /// Neighbourhoods tried (each replans `group` agents). Deterministic.
    pub iterations: u64,
    /// Agents replanned together.
    pub group: usize,
    /// Cap on the space-time A* states expanded over all rounds (deterministic work budget:
    /// it bounds the time on very large instances, where each round is costly).
    pub expansions: u64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        Self {
            iterations: 300,
            group: 8,
            expansions: 20_000_000,
        }
    }
}

/// What the refinement did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RefineStats {
    /// Neighbourhoods tried.
    pub iterations: u64,
    /// Neighbourhoods whose new paths were kept.
    pub accepted: u64,
    /// Sum of costs before.
    pub initial_cost: u64,
    /// Sum of costs after.
    pub final_cost: u64,
    /// Space-time A* states expanded.
    pub expansions: u64,
}

/// Paths and their space-time reservation table.
struct Paths<'p> {
    problem: &'p PlanningProblem<'p>,
    cells: usize,
    /// Cells of each agent from time 0 until it settles on its goal (the path's cost is
    /// `len − 1`); it waits on the goal afterwards.
    paths: Vec<Vec<u32>>,
    /// Rows of the reservation table (times 0..horizon).
    horizon: usize,
    /// `table[t * cells + v]`: the agent on `v` at time `t`, or [`NONE`].
    table: Vec<u32>,
    /// Whether each agent's path is in the table.
    in_table: Vec<bool>,
    /// The agent whose goal each cell is, or [`NONE`].
    goal_owner: Vec<u32>,
}

impl<'p> Paths<'p> {
    fn new(problem: &'p PlanningProblem<'p>, plan: &Plan) -> Self {
        let n = plan.agents();
        let cells = problem.graph.cells();
        let paths: Vec<Vec<u32>> = (0..n)
            .map(|i| {
                let goal = problem.goals[i];
                let settle = (0..plan.len())
                    .rposition(|t| plan.cell(i, t) != goal)
                    .map_or(0, |t| t + 1);
                (0..=settle).map(|t| plan.cell(i, t)).collect()
            })
            .collect();
        let mut goal_owner = vec![NONE; cells];
        for (i, &g) in problem.goals.iter().enumerate() {
            goal_owner[g as usize] = i as u32;
        }
        let horizon = paths.iter().map(Vec::len).max().unwrap_or(1);
        let mut p = Self {
            problem,
            cells,
            paths,
            horizon: 0,
            table: Vec::new(),
            in_table: vec![false; n],
            goal_owner,
        };
        p.grow(horizon);
        for i in 0..n {
            p.insert(i);
        }
        p
    }

    #[inline]
    fn cost(&self, i: usize) -> u64 {
        self.paths[i].len() as u64 - 1
    }

    /// Cell of agent `i` at time `t`.
    #[inline]
    fn at(&self, i: usize, t: usize) -> u32 {
        let p = &self.paths[i];
        p[t.min(p.len() - 1)]
    }

    /// The agent on `v` at time `t` (agents in the table only).
    #[inline]
    fn occupant(&self, t: usize, v: u32) -> u32 {
        if t < self.horizon {
            self.table[t * self.cells + v as usize]
        } else {
            let j = self.goal_owner[v as usize];
            if j != NONE && self.in_table[j as usize] {
                j
            } else {
                NONE
            }
        }
    }

    /// Extends the table to `horizon` rows; agents in the table wait on their goals there.
    fn grow(&mut self, horizon: usize) {
        if horizon <= self.horizon {
            return;
        }
        let old = self.horizon;
        self.table.resize(horizon * self.cells, NONE);
        self.horizon = horizon;
        for i in 0..self.paths.len() {
            if self.in_table[i] {
                let g = self.problem.goals[i] as usize;
                for t in old..horizon {
                    self.table[t * self.cells + g] = i as u32;
                }
            }
        }
    }

    fn insert(&mut self, i: usize) {
        self.grow(self.paths[i].len());
        for t in 0..self.horizon {
            let v = self.at(i, t) as usize;
            self.table[t * self.cells + v] = i as u32;
        }
        self.in_table[i] = true;
    }

    fn remove(&mut self, i: usize) {
        for t in 0..self.horizon {
            let v = self.at(i, t) as usize;
            self.table[t * self.cells + v] = NONE;
        }
        self.in_table[i] = false;
    }

    /// Test check: the table holds exactly the paths of the agents in it, without conflicts.
    #[cfg(test)]
    fn check(&self, when: &str) {
        let mut expect = vec![NONE; self.table.len()];
        for i in 0..self.paths.len() {
            if !self.in_table[i] {
                continue;
            }
            for t in 0..self.horizon {
                let v = self.at(i, t) as usize;
                let e = &mut expect[t * self.cells + v];
                assert!(*e == NONE, "{when}: agents {} and {i} on {v} at {t}", *e);
                *e = i as u32;
            }
        }
        assert!(expect == self.table, "{when}: table differs from the paths");
    }

    /// The earliest time agent `i` may settle on its goal: after the last visit of anyone
    /// else in the table.
    fn goal_free_from(&self, i: usize) -> usize {
        let g = self.problem.goals[i];
        (0..self.horizon)
            .rev()
            .find(|&t| {
                let j = self.table[t * self.cells + g as usize];
                j != NONE && j as usize != i
            })
            .map_or(0, |t| t + 1)
    }
}

/// Space-time A* buffers, reused across searches.
#[derive(Default)]
struct SpaceTimeSearch {
    /// Per state (t * cells + v): the search generation that last reached it and its
    /// predecessor cell (side by side: one cache line per state visit).
    states: Vec<(u32, u32)>,
    generation: u32,
    /// Open states `(cell, time)` by f value (the heuristic is consistent, so f never goes
    /// down); last in, first out within a bucket, which prefers deeper states.
    buckets: Vec<Vec<(u32, u32)>>,
    /// States expanded so far.
    expansions: u64,
}

impl SpaceTimeSearch {
    /// The cheapest conflict-free path of agent `i` (not in the table) from its start that
    /// settles on its goal, arriving before `limit` and at the latest at `bound`; `None` when
    /// there is none.
    fn plan(&mut self, paths: &Paths<'_>, i: usize, limit: usize, bound: u64) -> Option<Vec<u32>> {
        let cells = paths.cells;
        let states = cells * limit;
        if self.states.len() < states {
            self.states.resize(states, (0, NONE));
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.states.fill((0, NONE));
            self.generation = 1;
        }
        let generation = self.generation;
        let graph = paths.problem.graph;
        let dist = paths.problem.distances[i];
        let goal = paths.problem.goals[i];
        let start = paths.paths[i][0];
        let settle_after = paths.goal_free_from(i);
        for b in &mut self.buckets {
            b.clear();
        }
        // Admissible: the agent needs its distance, and cannot settle before `settle_after`.
        let floor = settle_after as u32;
        let f = |g: u32, v: u32| g.saturating_add(dist[v as usize]).max(floor);
        let top = bound.min(u32::MAX as u64 - 1) as usize;
        let first = f(0, start) as usize;
        if first > top {
            return None;
        }
        if self.buckets.len() <= top {
            self.buckets.resize_with(top + 1, Vec::new);
        }
        self.buckets[first].push((start, 0));
        let mut current = first;
        loop {
            let Some((v, t)) = self.buckets[current].pop() else {
                current += 1;
                if current > top {
                    return None;
                }
                continue;
            };
            self.expansions += 1;
            let t = t as usize;
            if v == goal && t >= settle_after {
                let mut path = vec![NONE; t + 1];
                let mut cell = v;
                for k in (0..=t).rev() {
                    path[k] = cell;
                    cell = self.states[k * cells + cell as usize].1;
                }
                return Some(path);
            }
            if t + 1 >= limit {
                continue;
            }
            for &u in graph.neighbours(v).iter().chain(std::iter::once(&v)) {
                let state = (t + 1) * cells + u as usize;
                if self.states[state].0 == generation {
                    continue;
                }
                if paths.occupant(t + 1, u) != NONE {
                    continue;
                }
                if u != v {
                    let j = paths.occupant(t, u);
                    if j != NONE && paths.occupant(t + 1, v) == j {
                        continue; // swap
                    }
                }
                let fu = f(t as u32 + 1, u) as usize;
                if fu > top {
                    continue;
                }
                self.states[state] = (generation, v);
                self.buckets[fu].push((u, t as u32 + 1));
            }
        }
    }
}

/// Improves `plan` (a solution of `problem`) and returns the better plan with statistics.
/// Stops early at `deadline` (which makes the result machine-dependent).
pub fn refine(
    problem: &PlanningProblem<'_>,
    plan: &Plan,
    config: &RefineConfig,
    rng: &mut StreamRng,
    deadline: Option<Instant>,
) -> (Plan, RefineStats) {
    let n = plan.agents();
    let mut paths = Paths::new(problem, plan);
    let mut stats = RefineStats {
        initial_cost: (0..n).map(|i| paths.cost(i)).sum(),
        ..Default::default()
    };
    let group_size = config.group.clamp(1, n.max(1));
    let mut search = SpaceTimeSearch::default();
    let mut group: Vec<usize> = Vec::with_capacity(group_size);
    let mut in_group = vec![false; n];
    let mut old: Vec<Vec<u32>> = Vec::with_capacity(group_size);
    if n >= 2 {
        for _ in 0..config.iterations {
            if deadline.is_some_and(|d| Instant::now() >= d)
                || search.expansions >= config.expansions
            {
                break;
            }
            stats.iterations += 1;
            choose_group(&paths, group_size, rng, &mut group, &mut in_group);
            let old_cost: u64 = group.iter().map(|&i| paths.cost(i)).sum();
            old.clear();
            for &i in &group {
                paths.remove(i);
                old.push(std::mem::take(&mut paths.paths[i]));
                paths.paths[i] = vec![old.last().expect("pushed")[0]];
            }
            let limit = paths.horizon + paths.horizon / 2 + 16;
            let mut new_cost = 0;
            let mut planned = 0;
            // Lower bounds of the agents still to plan: a path that leaves them no room to
            // beat the old cost is not worth finding.
            let mut rest: u64 = group
                .iter()
                .map(|&i| problem.distances[i][paths.paths[i][0] as usize] as u64)
                .sum();
            for &i in &group {
                rest -= problem.distances[i][paths.paths[i][0] as usize] as u64;
                let Some(bound) = old_cost.checked_sub(1 + new_cost + rest) else {
                    break;
                };
                let Some(p) = search.plan(&paths, i, limit, bound) else {
                    break;
                };
                new_cost += p.len() as u64 - 1;
                paths.paths[i] = p;
                paths.insert(i);
                planned += 1;
            }
            #[cfg(test)]
            paths.check("after planning");
            if planned == group.len() && new_cost < old_cost {
                stats.accepted += 1;
            } else {
                // Take every new path out before putting the old ones back: an old path may
                // cross a new one.
                for &i in &group {
                    if paths.in_table[i] {
                        paths.remove(i);
                    }
                }
                for (k, &i) in group.iter().enumerate() {
                    paths.paths[i] = std::mem::take(&mut old[k]);
                    paths.insert(i);
                }
            }
            for &i in &group {
                in_group[i] = false;
            }
            #[cfg(test)]
            paths.check("after the round");
        }
    }
    stats.final_cost = (0..n).map(|i| paths.cost(i)).sum();
    stats.expansions = search.expansions;
    let makespan = paths.paths.iter().map(Vec::len).max().unwrap_or(1);
    let mut cells = Vec::with_capacity(makespan * n);
    for t in 0..makespan {
        for i in 0..n {
            cells.push(paths.at(i, t));
        }
    }
    (Plan::from_configs(n, cells), stats)
}

/// Picks a group: half the time an agent that is late plus the agents in the way of its
/// shortest path (agent-based neighbourhood), else agents at random; shuffled.
fn choose_group(
    paths: &Paths<'_>,
    size: usize,
    rng: &mut StreamRng,
    group: &mut Vec<usize>,
    in_group: &mut [bool],
) {
    let n = paths.paths.len();
    group.clear();
    let mut add = |i: usize, group: &mut Vec<usize>| {
        if group.len() < size && !in_group[i] {
            in_group[i] = true;
            group.push(i);
        }
    };
    if rng.random_bool(0.5) {
        // A late agent: delay = cost − distance; pick one at random among the late.
        let late: Vec<usize> = (0..n)
            .filter(|&i| {
                let d = paths.problem.distances[i][paths.paths[i][0] as usize] as u64;
                paths.cost(i) > d
            })
            .collect();
        if !late.is_empty() {
            let a = late[rng.random_range(0..late.len() as u32) as usize];
            add(a, group);
            // Walk its shortest path (ties at random) and collect who stands there around
            // that time.
            let graph = paths.problem.graph;
            let dist = paths.problem.distances[a];
            let mut v = paths.paths[a][0];
            let mut t = 0usize;
            while dist[v as usize] > 0 && group.len() < size {
                for dt in [0usize, 1] {
                    let j = paths.occupant(t + dt, v);
                    if j != NONE {
                        add(j as usize, group);
                    }
                }
                let closer: Vec<u32> = graph
                    .neighbours(v)
                    .iter()
                    .copied()
                    .filter(|&u| dist[u as usize] < dist[v as usize])
                    .collect();
                if closer.is_empty() {
                    break;
                }
                v = closer[rng.random_range(0..closer.len() as u32) as usize];
                t += 1;
            }
        }
    }
    while group.len() < size {
        let i = rng.random_range(0..n as u32) as usize;
        add(i, group);
    }
    for k in (1..group.len()).rev() {
        let j = rng.random_range(0..=k as u32) as usize;
        group.swap(k, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::search::{SearchConfig, solve};
    use panofleet_engine::prelude::{Cell, DistanceTable, GridMap};
    use panofleet_engine::rng::stream;
    use panofleet_pibt::GridGraph;

    #[test]
    fn refinement_keeps_the_table_consistent_and_never_raises_the_cost() {
        // An open 8×8 room with a wall in the middle and 12 agents crossing it.
        let mut map = GridMap::new(8, 8);
        for r in 1..7 {
            map.set_blocked(Cell::new(r, 4), true);
        }
        let starts: Vec<Cell> = (0..12).map(|k| Cell::new(k % 8, k / 8)).collect();
        let goals: Vec<Cell> = (0..12).map(|k| Cell::new(7 - k % 8, 7 - k / 8)).collect();
        let graph = GridGraph::new(&map);
        let tables: Vec<DistanceTable> = goals
            .iter()
            .map(|g| DistanceTable::compute(&map, *g))
            .collect();
        let slices: Vec<&[u32]> = tables.iter().map(|t| t.as_slice()).collect();
        let goal_index: Vec<u32> = goals.iter().map(|c| graph.index(*c)).collect();
        let start_index: Vec<u32> = starts.iter().map(|c| graph.index(*c)).collect();
        let problem = PlanningProblem {
            graph: &graph,
            distances: &slices,
            goals: &goal_index,
        };
        let first = solve(
            &problem,
            &start_index,
            &SearchConfig {
                refine: false,
                ..Default::default()
            },
            0,
        )
        .best
        .expect("solvable");
        let config = RefineConfig {
            iterations: 200,
            group: 4,
            ..RefineConfig::default()
        };
        let (plan, stats) = refine(&problem, &first, &config, &mut stream(0, "test", 0), None);
        assert_eq!(stats.initial_cost, first.sum_of_costs(&goal_index));
        assert_eq!(stats.final_cost, plan.sum_of_costs(&goal_index));
        assert!(stats.final_cost <= stats.initial_cost);
        assert!(stats.accepted > 0);
    }
}
