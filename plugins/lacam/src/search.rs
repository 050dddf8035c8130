//! The LaCAM search (Okumura, "LaCAM: Search-Based Algorithm for Quick Multi-Agent
//! Pathfinding", AAAI 2023, Algorithm 1) and its LaCAM* refinement (Okumura, "Improving LaCAM
//! for Scalable Eventually Optimal Multi-Agent Pathfinding", IJCAI 2023, Algorithm 2).
//!
//! High-level nodes are configurations (one cell per agent), searched depth first; each keeps
//! a breadth-first tree of low-level constraints ("agent k moves to cell v") that it hands,
//! one per visit, to the PIBT configuration generator, so successors are generated lazily and
//! the search is complete. LaCAM* keeps searching after the first solution: an edge to an
//! already known configuration rewires parents and lowers costs (g) Dijkstra-style, nodes
//! whose g + h cannot beat the best solution are pruned, and the best solution is kept. The
//! cost is LaCAM*'s sum of loss: each agent pays 1 per step unless it waits on its goal.
//!
//! With a [`NodeGuide`] (`Lacam(guide: Dcc)`), every new node up to the guide's budget asks
//! it for each agent's candidate ranking from that node's configuration (a learnt policy's
//! action preferences); the generator then runs CS-PIBT (PIBT over those rankings) and the
//! node's low-level constraints try the constrained agent's cells in the same order. Nodes
//! past the budget use PIBT's distance ranking, so the search stays complete.
//!
//! Data-oriented: configurations and priority orders live in flat arenas (n cells per node),
//! low-level nodes and graph edges are arena-allocated linked lists, and configurations are
//! found through a hash table of node ids (no per-node allocation).

use std::time::{Duration, Instant};

use hashbrown::HashTable;
use panofleet_engine::rng::{StreamRng, stream};
use panofleet_pibt::{
    CellRanking, ConfigGenerator, NONE, PlanningProblem, Ranking, SharedStream, advance_order,
};
use rand::RngExt;

use crate::plan::{Plan, edge_cost};
use crate::refine::{RefineConfig, RefineStats, refine};

/// Search limits and options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchConfig {
    /// Keep improving the solution after the first one (LaCAM*).
    pub refine: bool,
    /// High-level iterations (one low-level node handed to the generator each) allowed
    /// before the first solution. Deterministic.
    pub iterations: u64,
    /// Further iterations of LaCAM* refinement after the first solution. Deterministic.
    pub refine_iterations: u64,
    /// Wall-clock cap on the whole search; makes results machine-dependent.
    pub time_limit: Option<Duration>,
    /// The PIBT swap technique in the configuration generator.
    pub swap: bool,
    /// Cap on the memory of stored configurations, bytes (deterministic: a node count).
    pub memory_limit: u64,
    /// Probability, when refining, of pushing the start node again after reaching a known
    /// configuration (LaCAM*'s random restarts).
    pub restart_probability: f64,
    /// Large-neighbourhood-search refinement of the best solution afterwards (0 turns it
    /// off). Deterministic.
    pub lns: RefineConfig,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            refine: true,
            iterations: 200_000,
            refine_iterations: 2_000,
            time_limit: None,
            swap: true,
            memory_limit: 512 << 20,
            restart_probability: 0.001,
            lns: RefineConfig::default(),
        }
    }
}

/// A source of candidate rankings for new search nodes (a learnt policy steering LaCAM's
/// configuration generator).
pub trait NodeGuide {
    /// Whether the guide still ranks new nodes (its budget is not spent).
    fn active(&self) -> bool;

    /// Memory the guide keeps for the search, bytes (counted in its memory cap).
    fn memory_bytes(&self) -> u64 {
        0
    }

    /// Fills `out` (one ranking per agent: its cell and free neighbours, best first) for
    /// the node at `config`, created from node `parent` at `parent_config` (`None` for the
    /// root); `node` and `parent` are the search's node ids, so that a guide can keep state
    /// per node (e.g. recurrent hidden states along the search tree). Returns false to leave
    /// the node unguided.
    fn rank(
        &mut self,
        node: u32,
        config: &[u32],
        parent: Option<(u32, &[u32])>,
        out: &mut [CellRanking],
    ) -> bool;
}

/// Why the search stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum StopReason {
    /// A solution was found and refinement was off.
    FirstSolution,
    /// Every configuration reachable within the bound was explored: the best solution is
    /// optimal for the sum of loss (or none exists).
    Exhausted,
    /// The iteration budget ran out.
    Iterations,
    /// The memory cap on stored configurations was reached.
    Memory,
    /// The wall-clock cap was reached.
    Time,
    /// Some agent's goal cannot be reached from its start at all.
    Unreachable,
}

/// What a search found, with its statistics.
#[derive(Clone, Debug, Default)]
pub struct SearchOutcome {
    /// The first solution found.
    pub first: Option<Plan>,
    /// The best solution found (equal to `first` without refinement).
    pub best: Option<Plan>,
    /// Why the search stopped.
    pub stop: Option<StopReason>,
    /// High-level iterations in total.
    pub iterations: u64,
    /// Iterations until the first solution.
    pub first_iterations: u64,
    /// High-level nodes created.
    pub nodes: u64,
    /// Low-level (constraint) nodes created.
    pub constraint_nodes: u64,
    /// High-level nodes the guide ranked (0 without one).
    pub guided_nodes: u64,
    /// Times the best solution's cost went down during LaCAM* refinement.
    pub improvements: u64,
    /// What the large-neighbourhood-search refinement did (sums of costs before and after).
    pub lns: RefineStats,
    /// Wall-clock time to the first solution (not deterministic).
    pub first_time: Duration,
    /// Wall-clock time of the whole search (not deterministic).
    pub time: Duration,
}

/// FNV-style multiply-xor over the cells with a final avalanche (the table's control bytes
/// use the top bits, so they must depend on every cell).
#[inline]
fn config_hash(config: &[u32]) -> u64 {
    let mut h = 0x243f_6a88_85a3_08d3u64 ^ config.len() as u64;
    for &v in config {
        h = (h.rotate_left(5) ^ v as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h
}

#[inline]
fn edge_hash(from: u32, to: u32) -> u64 {
    let key = ((from as u64) << 32) | to as u64;
    let h = key.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    h ^ (h >> 31)
}

/// A low-level node: the constraint "agent `who` moves to `cell`" on top of its parent's.
#[derive(Clone, Copy, Debug)]
struct Constraint {
    parent: u32,
    who: u32,
    cell: u32,
    depth: u32,
    /// Next low-level node in the owning high-level node's queue.
    next: u32,
}

/// An edge of the configuration graph (successor found from a high-level node), with its
/// cost.
#[derive(Clone, Copy, Debug)]
struct Edge {
    to: u32,
    cost: u32,
    next: u32,
}

/// High-level nodes in structure-of-arrays form.
#[derive(Default)]
struct Nodes {
    agents: usize,
    config: Vec<u32>,
    order: Vec<u32>,
    hash: Vec<u64>,
    parent: Vec<u32>,
    g: Vec<u64>,
    h: Vec<u64>,
    queue_head: Vec<u32>,
    queue_tail: Vec<u32>,
    first_edge: Vec<u32>,
    /// Slot of the node's rankings in `Search::rankings` ([`NONE`]: unguided).
    ranking_slot: Vec<u32>,
}

impl Nodes {
    fn len(&self) -> usize {
        self.parent.len()
    }

    #[inline]
    fn config(&self, id: u32) -> &[u32] {
        let s = id as usize * self.agents;
        &self.config[s..s + self.agents]
    }

    #[inline]
    fn order(&self, id: u32) -> &[u32] {
        let s = id as usize * self.agents;
        &self.order[s..s + self.agents]
    }
}

/// The search state.
struct Search<'p, 'g> {
    problem: &'p PlanningProblem<'p>,
    config: SearchConfig,
    nodes: Nodes,
    constraints: Vec<Constraint>,
    edges: Vec<Edge>,
    /// Known edges by (from, to), for de-duplication.
    edge_set: HashTable<(u32, u32)>,
    table: HashTable<u32>,
    open: Vec<u32>,
    generator: ConfigGenerator,
    ties: SharedStream,
    rng: StreamRng,
    by_tiebreak: Vec<u32>,
    guide: Option<&'g mut dyn NodeGuide>,
    /// Rankings of guided nodes, n per slot.
    rankings: Vec<CellRanking>,
    // Scratch.
    fixed: Vec<(u32, u32)>,
    next_config: Vec<u32>,
    next_order: Vec<u32>,
    rewire_queue: std::collections::VecDeque<u32>,
}

/// Plans paths from `starts` to the goals of `problem`; `seed` drives every random choice.
pub fn solve(
    problem: &PlanningProblem<'_>,
    starts: &[u32],
    config: &SearchConfig,
    seed: u64,
) -> SearchOutcome {
    solve_guided(problem, starts, config, seed, None)
}

/// [`solve`] with new nodes ranked by `guide` while it is active.
pub fn solve_guided(
    problem: &PlanningProblem<'_>,
    starts: &[u32],
    config: &SearchConfig,
    seed: u64,
    guide: Option<&mut dyn NodeGuide>,
) -> SearchOutcome {
    let clock = Instant::now();
    let n = starts.len();
    let mut out = SearchOutcome::default();
    let unreachable = (0..n).any(|i| problem.distances[i][starts[i] as usize] == u32::MAX);
    if unreachable {
        out.stop = Some(StopReason::Unreachable);
        return out;
    }
    // Tie-break: agents farther from their goal at the start go first (LaCAM's initial
    // priorities d_i / N), then the lower id.
    let mut by_tiebreak: Vec<u32> = (0..n as u32).collect();
    by_tiebreak.sort_by(|&a, &b| {
        let (da, db) = (
            problem.distances[a as usize][starts[a as usize] as usize],
            problem.distances[b as usize][starts[b as usize] as usize],
        );
        db.cmp(&da).then(a.cmp(&b))
    });
    let mut s = Search {
        problem,
        config: *config,
        nodes: Nodes {
            agents: n,
            ..Default::default()
        },
        constraints: Vec::new(),
        edges: Vec::new(),
        edge_set: HashTable::new(),
        table: HashTable::new(),
        open: Vec::new(),
        generator: ConfigGenerator::new(config.swap),
        ties: SharedStream(stream(seed, "lacam.tiebreak", 0)),
        rng: stream(seed, "lacam.search", 0),
        by_tiebreak,
        guide,
        rankings: Vec::new(),
        fixed: Vec::new(),
        next_config: vec![0; n],
        next_order: Vec::with_capacity(n),
        rewire_queue: Default::default(),
    };
    s.run(starts, clock, &mut out);
    if config.refine
        && config.lns.iterations > 0
        && let Some(best) = &out.best
    {
        let deadline = config.time_limit.map(|d| clock + d);
        let mut rng = stream(seed, "lacam.refine", 0);
        let (plan, stats) = refine(problem, best, &config.lns, &mut rng, deadline);
        out.lns = stats;
        out.best = Some(plan);
    }
    out.nodes = s.nodes.len() as u64;
    out.constraint_nodes = s.constraints.len() as u64;
    out.guided_nodes = (s.rankings.len() / n.max(1)) as u64;
    out.time = clock.elapsed();
    out
}

impl Search<'_, '_> {
    fn h_value(&self, config: &[u32]) -> u64 {
        config
            .iter()
            .enumerate()
            .map(|(i, &v)| self.problem.distances[i][v as usize] as u64)
            .sum()
    }

    fn is_goal(&self, id: u32) -> bool {
        self.nodes.config(id) == self.problem.goals
    }

    /// Adds a high-level node for `next_config` (order in `next_order`) with its root
    /// constraint; returns its id.
    fn push_node(&mut self, parent: u32, g: u64, hash: u64) -> u32 {
        let id = self.nodes.len() as u32;
        let h = self.h_value(&self.next_config);
        let nodes = &mut self.nodes;
        nodes.config.extend_from_slice(&self.next_config);
        nodes.order.extend_from_slice(&self.next_order);
        nodes.hash.push(hash);
        nodes.parent.push(parent);
        nodes.g.push(g);
        nodes.h.push(h);
        let root = self.constraints.len() as u32;
        self.constraints.push(Constraint {
            parent: NONE,
            who: NONE,
            cell: NONE,
            depth: 0,
            next: NONE,
        });
        nodes.queue_head.push(root);
        nodes.queue_tail.push(root);
        nodes.first_edge.push(NONE);
        let hashes = &nodes.hash;
        self.table.insert_unique(hash, id, |&k| hashes[k as usize]);
        let mut slot = NONE;
        if let Some(guide) = self.guide.as_deref_mut()
            && guide.active()
        {
            let n = self.nodes.agents;
            let start = self.rankings.len();
            self.rankings.resize(start + n, [NONE; 5]);
            let parent_config = (parent != NONE).then(|| {
                let s = parent as usize * n;
                (parent, &self.nodes.config[s..s + n])
            });
            let s = id as usize * n;
            if guide.rank(
                id,
                &self.nodes.config[s..s + n],
                parent_config,
                &mut self.rankings[start..],
            ) {
                slot = (start / n.max(1)) as u32;
            } else {
                self.rankings.truncate(start);
            }
        }
        self.nodes.ranking_slot.push(slot);
        id
    }

    /// The rankings of node `id` for the generator.
    fn ranking(&self, id: u32) -> Ranking<'_> {
        let slot = self.nodes.ranking_slot[id as usize];
        if slot == NONE {
            return Ranking::Distance;
        }
        let n = self.nodes.agents;
        let s = slot as usize * n;
        Ranking::Given(&self.rankings[s..s + n])
    }

    /// Records the edge `from → to` (once); returns its cost.
    fn add_edge(&mut self, from: u32, to: u32) -> u64 {
        let hash = edge_hash(from, to);
        let edges = &self.edges;
        if let Some(&(_, e)) = self
            .edge_set
            .find(hash, |&(f, e)| f == from && edges[e as usize].to == to)
        {
            return self.edges[e as usize].cost as u64;
        }
        let cost = edge_cost(
            self.nodes.config(from),
            self.nodes.config(to),
            self.problem.goals,
        );
        let e = self.edges.len() as u32;
        self.edges.push(Edge {
            to,
            cost: cost as u32,
            next: self.nodes.first_edge[from as usize],
        });
        self.nodes.first_edge[from as usize] = e;
        let edges = &self.edges;
        self.edge_set.insert_unique(hash, (from, e), |&(f, e)| {
            edge_hash(f, edges[e as usize].to)
        });
        cost
    }

    /// Offers the path through `from → to` (cost `cost`) to `to`, and passes any lowering of
    /// g on along known edges (LaCAM*'s Dijkstra-style rewiring); returns whether `goal`'s
    /// g went down.
    fn relax(&mut self, from: u32, to: u32, cost: u64, goal: u32) -> bool {
        let g = self.nodes.g[from as usize] + cost;
        if g >= self.nodes.g[to as usize] {
            return false;
        }
        self.nodes.g[to as usize] = g;
        self.nodes.parent[to as usize] = from;
        let mut improved = to == goal;
        self.reopen(to, goal);
        self.rewire_queue.clear();
        self.rewire_queue.push_back(to);
        while let Some(a) = self.rewire_queue.pop_front() {
            let mut e = self.nodes.first_edge[a as usize];
            while e != NONE {
                let edge = self.edges[e as usize];
                e = edge.next;
                let g = self.nodes.g[a as usize] + edge.cost as u64;
                if g < self.nodes.g[edge.to as usize] {
                    self.nodes.g[edge.to as usize] = g;
                    self.nodes.parent[edge.to as usize] = a;
                    improved |= edge.to == goal;
                    self.rewire_queue.push_back(edge.to);
                    self.reopen(edge.to, goal);
                }
            }
        }
        improved
    }

    /// After a solution exists, a node whose g went down may now beat it although it was
    /// pruned before: put it back on OPEN while it has successors left to generate (keeps
    /// LaCAM* eventually optimal).
    fn reopen(&mut self, id: u32, goal: u32) {
        if goal != NONE
            && id != goal
            && self.nodes.queue_head[id as usize] != NONE
            && self.nodes.g[id as usize] + self.nodes.h[id as usize] < self.nodes.g[goal as usize]
        {
            self.open.push(id);
        }
    }

    /// Takes the next low-level node of `id`, breadth first; its children constrain the next
    /// agent in `id`'s priority order to each of its cells (shuffled).
    fn next_constraint(&mut self, id: u32) -> Option<u32> {
        let head = self.nodes.queue_head[id as usize];
        if head == NONE {
            return None;
        }
        let c = self.constraints[head as usize];
        self.nodes.queue_head[id as usize] = c.next;
        if c.next == NONE {
            self.nodes.queue_tail[id as usize] = NONE;
        }
        let n = self.nodes.agents;
        if (c.depth as usize) < n {
            let who = self.nodes.order(id)[c.depth as usize];
            let v = self.nodes.config(id)[who as usize];
            let mut cells = [NONE; 5];
            let len;
            if let Ranking::Given(rankings) = self.ranking(id) {
                // A guided node tries the constrained agent's cells in its ranking's order.
                cells = rankings[who as usize];
                len = cells.iter().position(|&u| u == NONE).unwrap_or(5);
            } else {
                let neighbours = self.problem.graph.neighbours(v);
                cells[..neighbours.len()].copy_from_slice(neighbours);
                cells[neighbours.len()] = v;
                len = neighbours.len() + 1;
                for k in (1..len).rev() {
                    let j = self.rng.random_range(0..=k as u32) as usize;
                    cells.swap(k, j);
                }
            }
            for &cell in &cells[..len] {
                let child = self.constraints.len() as u32;
                self.constraints.push(Constraint {
                    parent: head,
                    who,
                    cell,
                    depth: c.depth + 1,
                    next: NONE,
                });
                let tail = self.nodes.queue_tail[id as usize];
                if tail == NONE {
                    self.nodes.queue_head[id as usize] = child;
                } else {
                    self.constraints[tail as usize].next = child;
                }
                self.nodes.queue_tail[id as usize] = child;
            }
        }
        Some(head)
    }

    /// The plan from the start to node `id`.
    fn extract(&self, id: u32) -> Plan {
        let mut chain = Vec::new();
        let mut k = id;
        while k != NONE {
            chain.push(k);
            k = self.nodes.parent[k as usize];
        }
        let n = self.nodes.agents;
        let mut cells = Vec::with_capacity(chain.len() * n);
        for &k in chain.iter().rev() {
            cells.extend_from_slice(self.nodes.config(k));
        }
        Plan::from_configs(n, cells)
    }

    fn run(&mut self, starts: &[u32], clock: Instant, out: &mut SearchOutcome) {
        let n = starts.len();
        let bytes_per_node = n as u64 * 8 + 64;
        let bytes_per_ranking = std::mem::size_of::<CellRanking>() as u64;
        self.next_config.copy_from_slice(starts);
        self.next_order.clear();
        self.next_order.extend_from_slice(&self.by_tiebreak);
        let start_hash = config_hash(starts);
        let root = self.push_node(NONE, 0, start_hash);
        self.open.push(root);
        let mut best = NONE;
        let mut refine_left = self.config.refine_iterations;
        loop {
            if best == NONE && out.iterations >= self.config.iterations {
                out.stop = Some(StopReason::Iterations);
                break;
            }
            if best != NONE && refine_left == 0 {
                out.stop = Some(StopReason::Iterations);
                break;
            }
            if let Some(limit) = self.config.time_limit
                && out.iterations.is_multiple_of(64)
                && clock.elapsed() >= limit
            {
                out.stop = Some(StopReason::Time);
                break;
            }
            let Some(&top) = self.open.last() else {
                out.stop = Some(StopReason::Exhausted);
                break;
            };
            if best == NONE && self.is_goal(top) {
                best = top;
                out.first = Some(self.extract(top));
                out.first_iterations = out.iterations;
                out.first_time = clock.elapsed();
                if !self.config.refine {
                    out.stop = Some(StopReason::FirstSolution);
                    break;
                }
            }
            if best != NONE
                && self.nodes.g[top as usize] + self.nodes.h[top as usize]
                    >= self.nodes.g[best as usize]
            {
                self.open.pop();
                continue;
            }
            let Some(constraint) = self.next_constraint(top) else {
                self.open.pop();
                continue;
            };
            out.iterations += 1;
            if best != NONE {
                refine_left -= 1;
            }
            // The fixed moves, root first.
            self.fixed.clear();
            let mut k = constraint;
            while self.constraints[k as usize].depth > 0 {
                let c = self.constraints[k as usize];
                self.fixed.push((c.who, c.cell));
                k = c.parent;
            }
            self.fixed.reverse();
            let s = top as usize * n;
            let ranking = {
                let slot = self.nodes.ranking_slot[top as usize];
                if slot == NONE {
                    Ranking::Distance
                } else {
                    let r = slot as usize * n;
                    Ranking::Given(&self.rankings[r..r + n])
                }
            };
            let ok = self.generator.generate_ranked(
                self.problem,
                &self.nodes.config[s..s + n],
                &self.nodes.order[s..s + n],
                &self.fixed,
                ranking,
                &mut self.ties,
                &mut self.next_config,
            );
            if !ok {
                continue;
            }
            let hash = config_hash(&self.next_config);
            let nodes = &self.nodes;
            let known = self
                .table
                .find(hash, |&id| nodes.config(id) == self.next_config.as_slice())
                .copied();
            if let Some(known) = known {
                let cost = self.add_edge(top, known);
                if self.relax(top, known, cost, best) {
                    out.improvements += 1;
                }
                self.open.push(known);
                if best != NONE && self.rng.random::<f64>() < self.config.restart_probability {
                    self.open.push(root);
                }
                continue;
            }
            let memory = self.nodes.len() as u64 * bytes_per_node
                + self.rankings.len() as u64 * bytes_per_ranking
                + self.guide.as_ref().map_or(0, |g| g.memory_bytes())
                + self.constraints.len() as u64 * std::mem::size_of::<Constraint>() as u64
                + self.edges.len() as u64 * std::mem::size_of::<Edge>() as u64;
            if memory >= self.config.memory_limit {
                out.stop = Some(StopReason::Memory);
                break;
            }
            let g = self.nodes.g[top as usize]
                + edge_cost(
                    self.nodes.config(top),
                    &self.next_config,
                    self.problem.goals,
                );
            advance_order(
                self.nodes.order(top),
                &self.next_config,
                self.problem.goals,
                &self.by_tiebreak,
                &mut self.next_order,
            );
            let id = self.push_node(top, g, hash);
            self.add_edge(top, id);
            if best == NONE || g + self.nodes.h[id as usize] < self.nodes.g[best as usize] {
                self.open.push(id);
            }
        }
        if best != NONE {
            out.best = Some(self.extract(best));
        }
    }
}
