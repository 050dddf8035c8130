//! PIBT's configuration generator (Okumura et al., "Priority Inheritance with Backtracking for
//! Iterative Multi-agent Path Finding", IJCAI 2019 / AIJ 2022, Algorithm 1): one collision-free
//! next configuration from the current one, agents deciding in priority order, a higher agent
//! that wants a lower agent's cell making it move first (priority inheritance) and trying its
//! next candidate when that agent cannot move (backtracking). Optional: the swap technique of
//! LaCAM* (Okumura, "Improving LaCAM for Scalable Eventually Optimal Multi-Agent Pathfinding",
//! IJCAI 2023, §5), which lets two agents meeting head-on in a corridor back out to a branch
//! and pass, and fixed moves for some agents (LaCAM's low-level constraints).
//!
//! An agent ranks its candidate cells by distance to its goal (PIBT as published) or by a
//! ranking the caller gives per agent ([`Ranking::Given`]: CS-PIBT, where a learnt policy's
//! action preferences become the candidate order; Veerapaneni et al., ICAPS 2024).
//!
//! The result never has a vertex conflict or a swap conflict, so the engine's step rules never
//! revert it.

use panofleet_engine::rng::StreamRng;
use rand::Rng;

use crate::graph::{GridGraph, NONE};

/// A source of tie-break bits: 64 random bits each time agent `agent` sorts its candidates.
pub trait TieBreak {
    /// Random bits for one decision of `agent`.
    fn draw(&mut self, agent: u32) -> u64;
}

/// One seeded stream per agent (the per-tick policy: an agent's draws do not depend on the
/// others').
#[derive(Clone, Debug)]
pub struct AgentStreams(pub Vec<StreamRng>);

impl TieBreak for AgentStreams {
    #[inline]
    fn draw(&mut self, agent: u32) -> u64 {
        self.0[agent as usize].next_u64()
    }
}

/// One seeded stream for all agents (a search such as LaCAM).
#[derive(Clone, Debug)]
pub struct SharedStream(pub StreamRng);

impl TieBreak for SharedStream {
    #[inline]
    fn draw(&mut self, _agent: u32) -> u64 {
        self.0.next_u64()
    }
}

/// What the generator plans on: the graph, each agent's distance to its goal by cell index,
/// and the goal cells.
#[derive(Clone, Copy)]
pub struct PlanningProblem<'a> {
    /// The free cells and their neighbours.
    pub graph: &'a GridGraph,
    /// `distances[i][v]`: shortest-path distance (moves) from cell `v` to agent `i`'s goal.
    pub distances: &'a [&'a [u32]],
    /// Goal cell index of each agent.
    pub goals: &'a [u32],
}

/// One agent's candidate cells, best first: its own cell and free neighbours (cell indices of
/// the [`GridGraph`]), [`NONE`] after the last.
pub type CellRanking = [u32; 5];

/// How agents order their candidate cells.
#[derive(Clone, Copy, Debug, Default)]
pub enum Ranking<'a> {
    /// By distance to the goal, then cells nobody stands on, then a seeded tie-break (PIBT).
    #[default]
    Distance,
    /// In the order given per agent (`rankings[agent]`), e.g. a learnt policy's action
    /// preferences (CS-PIBT). Each ranking must hold only the agent's cell and its free
    /// neighbours, each at most once; cells left out are never taken (the agent's own cell
    /// always stays available as the last resort, as in PIBT).
    Given(&'a [CellRanking]),
}

/// Reusable buffers of PIBT: per-cell occupancy now and next, per-agent next cell.
#[derive(Clone, Debug, Default)]
pub struct ConfigGenerator {
    swap: bool,
    occupied_now: Vec<u32>,
    occupied_next: Vec<u32>,
    next: Vec<u32>,
    /// Calls of the PIBT function in the last generation (priority inheritance included).
    pub calls: u64,
}

/// Candidates of one agent: its neighbours and its own cell, best first.
#[derive(Clone, Copy)]
struct Candidates {
    cells: [u32; 5],
    len: usize,
}

impl ConfigGenerator {
    /// A generator; `swap` turns on the corridor swap technique of LaCAM*.
    pub fn new(swap: bool) -> Self {
        Self {
            swap,
            ..Default::default()
        }
    }

    /// Whether the swap technique is on.
    pub fn swap(&self) -> bool {
        self.swap
    }

    /// Writes the next configuration into `out` (one cell index per agent).
    ///
    /// `from` is the current configuration, `order` the agents from highest to lowest
    /// priority, `constraints` moves fixed in advance as `(agent, cell)` (each cell `from[agent]`
    /// or one of its neighbours). Returns false, leaving `out` unspecified, when the constraints
    /// collide or leave some agent no cell; without constraints it always succeeds.
    pub fn generate<T: TieBreak>(
        &mut self,
        problem: &PlanningProblem<'_>,
        from: &[u32],
        order: &[u32],
        constraints: &[(u32, u32)],
        ties: &mut T,
        out: &mut [u32],
    ) -> bool {
        self.generate_ranked(
            problem,
            from,
            order,
            constraints,
            Ranking::Distance,
            ties,
            out,
        )
    }

    /// [`generate`](Self::generate) with the candidate order of `ranking` (the tie-break
    /// source is only drawn from for [`Ranking::Distance`]).
    #[allow(clippy::too_many_arguments)]
    pub fn generate_ranked<T: TieBreak>(
        &mut self,
        problem: &PlanningProblem<'_>,
        from: &[u32],
        order: &[u32],
        constraints: &[(u32, u32)],
        ranking: Ranking<'_>,
        ties: &mut T,
        out: &mut [u32],
    ) -> bool {
        let n = from.len();
        let cells = problem.graph.cells();
        if self.occupied_now.len() != cells {
            self.occupied_now = vec![NONE; cells];
            self.occupied_next = vec![NONE; cells];
        }
        self.next.clear();
        self.next.resize(n, NONE);
        self.calls = 0;
        for (i, &v) in from.iter().enumerate() {
            self.occupied_now[v as usize] = i as u32;
        }
        let mut run = Run {
            problem,
            from,
            ranking,
            generator: self,
            ties,
        };
        let ok = run.apply_constraints(constraints) && run.plan_all(order);
        if ok {
            out.copy_from_slice(&self.next);
        }
        for (i, &v) in from.iter().enumerate() {
            self.occupied_now[v as usize] = NONE;
            let u = self.next[i];
            if u != NONE {
                self.occupied_next[u as usize] = NONE;
            }
        }
        ok
    }
}

/// One generation: the borrowed inputs plus the scratch state.
struct Run<'g, 'p, T> {
    problem: &'p PlanningProblem<'p>,
    from: &'p [u32],
    ranking: Ranking<'p>,
    generator: &'g mut ConfigGenerator,
    ties: &'g mut T,
}

impl<T: TieBreak> Run<'_, '_, T> {
    fn apply_constraints(&mut self, constraints: &[(u32, u32)]) -> bool {
        let g = &mut *self.generator;
        for &(i, u) in constraints {
            if g.occupied_next[u as usize] != NONE {
                return false;
            }
            let j = g.occupied_now[u as usize];
            if j != NONE && j != i && g.next[j as usize] == self.from[i as usize] {
                return false;
            }
            g.next[i as usize] = u;
            g.occupied_next[u as usize] = i;
        }
        true
    }

    fn plan_all(&mut self, order: &[u32]) -> bool {
        for &i in order {
            if self.generator.next[i as usize] == NONE && !self.plan(i) {
                return false;
            }
        }
        true
    }

    /// The candidates of agent `i`: neighbours and stay, by distance to the goal, then cells
    /// nobody stands on, then random; or in the given ranking.
    fn candidates(&mut self, i: u32) -> Candidates {
        if let Ranking::Given(rankings) = self.ranking {
            let cells = rankings[i as usize];
            let len = cells.iter().position(|&u| u == NONE).unwrap_or(5);
            return Candidates { cells, len };
        }
        let v = self.from[i as usize];
        let graph = self.problem.graph;
        let dist = self.problem.distances[i as usize];
        let mut c = Candidates {
            cells: [NONE; 5],
            len: 0,
        };
        let mut keys = [0u64; 5];
        let mut bits = self.ties.draw(i);
        let occupied = &self.generator.occupied_now;
        for &u in graph.neighbours(v).iter().chain(std::iter::once(&v)) {
            let other = occupied[u as usize];
            let taken = (other != NONE && other != i) as u64;
            let key = ((dist[u as usize] as u64) << 16) | (taken << 12) | (bits & 0xfff);
            bits >>= 12;
            // Insertion sort: at most five entries.
            let mut k = c.len;
            while k > 0 && keys[k - 1] > key {
                keys[k] = keys[k - 1];
                c.cells[k] = c.cells[k - 1];
                k -= 1;
            }
            keys[k] = key;
            c.cells[k] = u;
            c.len += 1;
        }
        c
    }

    /// PIBT for agent `i` (not yet planned); true when it got a cell it wanted without
    /// being forced to stay.
    fn plan(&mut self, i: u32) -> bool {
        self.generator.calls += 1;
        let v = self.from[i as usize];
        let mut c = self.candidates(i);
        let partner = if self.generator.swap {
            self.swap_partner(i, &c)
        } else {
            NONE
        };
        if partner != NONE {
            c.cells[..c.len].reverse();
        }
        for k in 0..c.len {
            let u = c.cells[k];
            let g = &mut *self.generator;
            if g.occupied_next[u as usize] != NONE {
                continue;
            }
            let j = g.occupied_now[u as usize];
            // The agent on u already moves onto our cell: that would be a swap.
            if j != NONE && g.next[j as usize] == v {
                continue;
            }
            g.occupied_next[u as usize] = i;
            g.next[i as usize] = u;
            if j != NONE && j != i && g.next[j as usize] == NONE && !self.plan(j) {
                continue;
            }
            let g = &mut *self.generator;
            if k == 0
                && partner != NONE
                && g.next[partner as usize] == NONE
                && g.occupied_next[v as usize] == NONE
            {
                // Pull the partner into the cell we leave.
                g.next[partner as usize] = v;
                g.occupied_next[v as usize] = partner;
            }
            return true;
        }
        let g = &mut *self.generator;
        g.next[i as usize] = v;
        g.occupied_next[v as usize] = i;
        false
    }

    /// The agent `i` should swap with (and pull behind it), or [`NONE`].
    fn swap_partner(&self, i: u32, c: &Candidates) -> u32 {
        let v = self.from[i as usize];
        let best = c.cells[0];
        if best == v {
            return NONE;
        }
        let g = &self.generator;
        // Head-on: the agent on i's preferred cell has to come through i's cell.
        let j = g.occupied_now[best as usize];
        if j != NONE
            && g.next[j as usize] == NONE
            && self.swap_required(i, j, v, best)
            && self.swap_possible(best, v)
        {
            return j;
        }
        // Clearing: an agent beside i will have to get past i further along i's way.
        for &u in self.problem.graph.neighbours(v) {
            let k = g.occupied_now[u as usize];
            if k == NONE || u == best {
                continue;
            }
            if self.swap_required(k, i, v, best) && self.swap_possible(best, v) {
                return k;
            }
        }
        NONE
    }

    /// Whether cell `u` is a dead end held by an agent that sits on its goal (such an agent
    /// need not make room, so the cell is no way out).
    #[inline]
    fn parked_dead_end(&self, u: u32) -> bool {
        if self.problem.graph.degree(u) != 1 {
            return false;
        }
        let a = self.generator.occupied_now[u as usize];
        a != NONE && self.problem.goals[a as usize] == u
    }

    /// The ways out of `at` other than `came_from`: their number (capped at 2) and one of them.
    #[inline]
    fn exits(&self, at: u32, came_from: u32) -> (usize, u32) {
        let mut count = 0;
        let mut exit = NONE;
        for &u in self.problem.graph.neighbours(at) {
            if u != came_from && !self.parked_dead_end(u) {
                count += 1;
                exit = u;
            }
        }
        (count, exit)
    }

    /// Simulates `pusher` (on `pusher_at`) pushing `puller` (on `puller_at`) along the pusher's
    /// way through a corridor without branches; true when at its end the two want to pass
    /// each other (the puller wants to go back, the pusher on), so one must make room.
    fn swap_required(&self, pusher: u32, puller: u32, pusher_at: u32, puller_at: u32) -> bool {
        let dp = self.problem.distances[pusher as usize];
        let dq = self.problem.distances[puller as usize];
        let (mut back, mut front) = (pusher_at, puller_at);
        let mut guard = self.problem.graph.cells();
        while dp[front as usize] < dp[back as usize] && guard > 0 {
            guard -= 1;
            let (count, exit) = self.exits(front, back);
            if count >= 2 {
                return false; // a branch: the puller can step aside
            }
            if count == 0 {
                break; // a dead end
            }
            (back, front) = (front, exit);
        }
        dq[back as usize] < dq[front as usize]
            && (dp[back as usize] == 0 || dp[front as usize] < dp[back as usize])
    }

    /// Whether backing out from `puller_at` away from `pusher_at` reaches a branch where two
    /// agents can pass each other.
    fn swap_possible(&self, pusher_at: u32, puller_at: u32) -> bool {
        let (mut back, mut front) = (pusher_at, puller_at);
        let mut guard = self.problem.graph.cells();
        while front != pusher_at && guard > 0 {
            guard -= 1;
            let (count, exit) = self.exits(front, back);
            if count >= 2 {
                return true;
            }
            if count == 0 {
                return false;
            }
            (back, front) = (front, exit);
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use panofleet_engine::prelude::{Cell, DistanceTable, GridMap};
    use panofleet_engine::rng::stream;

    /// Calls `f` with the planning problem of `goals` on `map`.
    fn with_problem(map: &GridMap, goals: &[Cell], f: impl FnOnce(&PlanningProblem<'_>)) {
        let graph = GridGraph::new(map);
        let tables: Vec<DistanceTable> = goals
            .iter()
            .map(|c| DistanceTable::compute(map, *c))
            .collect();
        let distances: Vec<&[u32]> = tables.iter().map(|t| t.as_slice()).collect();
        let goal_index: Vec<u32> = goals.iter().map(|c| graph.index(*c)).collect();
        f(&PlanningProblem {
            graph: &graph,
            distances: &distances,
            goals: &goal_index,
        });
    }

    #[test]
    fn lower_agent_makes_room_for_higher() {
        // A corridor of four cells with a pocket below the third: agent 0 (higher) goes from
        // the left end to the right end through agent 1, which sits on its goal in its way and
        // must step aside (not back into agent 0: that would be a swap).
        let mut map = GridMap::new(2, 4);
        for c in [0, 1, 3] {
            map.set_blocked(Cell::new(1, c), true);
        }
        with_problem(&map, &[Cell::new(0, 3), Cell::new(0, 1)], |p| {
            let g = p.graph;
            let from = [g.index(Cell::new(0, 0)), g.index(Cell::new(0, 1))];
            let mut out = [0; 2];
            let mut generator = ConfigGenerator::new(false);
            let mut ties = SharedStream(stream(0, "test", 0));
            assert!(generator.generate(p, &from, &[0, 1], &[], &mut ties, &mut out));
            assert_eq!(out[0], from[1]);
            assert_eq!(out[1], g.index(Cell::new(0, 2)));
        });
    }

    #[test]
    fn colliding_constraints_fail_and_leave_the_buffers_clean() {
        let map = GridMap::new(1, 3);
        with_problem(&map, &[Cell::new(0, 2), Cell::new(0, 0)], |p| {
            let mut generator = ConfigGenerator::new(false);
            let mut ties = SharedStream(stream(0, "test", 0));
            let mut out = [0; 2];
            // Both constrained onto the middle cell.
            let both = [(0, 1), (1, 1)];
            assert!(!generator.generate(p, &[0, 2], &[0, 1], &both, &mut ties, &mut out));
            // An unconstrained call succeeds afterwards.
            assert!(generator.generate(p, &[0, 2], &[0, 1], &[], &mut ties, &mut out));
            assert_ne!(out[0], out[1]);
        });
    }
}
