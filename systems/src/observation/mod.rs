//! Sense stage: builds every agent's l×l observation into one contiguous
//! [agents × 6 × l × l] buffer (channels: other agents, obstacles, then the four heuristic
//! channels up, down, left, right — 1 where that move lowers the shortest-path distance to
//! the agent's goal; the DCC/DHC observation), and each agent's neighbour list (the agents
//! inside its window), without per-agent allocation.

use std::collections::HashMap;
use std::sync::Arc;

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;

/// The observation buffer and the neighbour lists, by agent id.
#[derive(Resource, Clone, Debug, Default)]
pub struct Observations {
    /// Window side l.
    pub fov: Fov,
    /// Agents × 6 × l × l values in {0, 1}, row-major per channel.
    pub data: Vec<f32>,
    /// Neighbour list of agent i: `neighbours[offsets[i]..offsets[i + 1]]`, ascending ids.
    pub neighbours: Vec<u32>,
    /// Offsets into `neighbours` (agents + 1 entries).
    pub offsets: Vec<u32>,
    /// Per-agent neighbour slots filled in parallel, then compacted into `neighbours`.
    slots: Vec<u32>,
    /// The map's byte planes, padded by the window radius.
    planes: PaddedPlanes,
}

impl Observations {
    /// Values per agent (6 × l × l).
    pub fn agent_len(&self) -> usize {
        self.fov.observation_len()
    }

    /// Agent `i`'s observation.
    pub fn agent(&self, i: usize) -> &[f32] {
        let n = self.agent_len();
        &self.data[i * n..(i + 1) * n]
    }

    /// Agent `i`'s neighbours (agents in its window, ascending ids, itself excluded).
    pub fn neighbours_of(&self, i: usize) -> &[u32] {
        &self.neighbours[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

/// Builds observations when [`ObservationConfig::enabled`] is set.
///
/// | system | responsibility |
/// |---|---|
/// | `build_observations` | the observation buffer and neighbour lists |
#[derive(Default)]
pub struct ObservationPlugin;

impl Plugin for ObservationPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let scene = sim.scene();
        let config = ObservationConfig {
            fov: scene.fov,
            boundary: scene.observation_boundary,
            enabled: false,
        };
        sim.insert_resource(config);
        sim.insert_resource(Observations::default());
        sim.add_systems(
            SimSystems::Sense,
            build_observations.run_if(|c: Res<ObservationConfig>| c.enabled),
        );
        Ok(())
    }

    fn name(&self) -> &str {
        "ObservationPlugin"
    }
}

/// Fills [`Observations`] from the agent index, the occupancy grid and the goal distances.
pub fn build_observations(
    config: Res<ObservationConfig>,
    grid: Res<OccupancyGrid>,
    index: Res<AgentIndex>,
    distances: Res<GoalDistances>,
    parallelism: Res<Parallelism>,
    mut obs: ResMut<Observations>,
) {
    let obs = &mut *obs;
    fill_observations(
        config.fov,
        config.boundary,
        &grid.map,
        grid.version,
        &index,
        &distances.tables,
        &parallelism,
        obs,
    );
}

/// Byte planes of the map padded by the window radius, so every window is a plain block
/// copy: blocked cells (the boundary's value outside), occupied cells (rewritten each tick),
/// and each goal's closer-move bits (0 outside), cached per goal until the grid changes.
#[derive(Clone, Debug, Default)]
struct PaddedPlanes {
    /// (grid version, radius, boundary, map width, map height) the planes were built for.
    key: Option<(u64, usize, Boundary, u32, u32)>,
    pad: usize,
    width: usize,
    blocked: Vec<u8>,
    occupied: Vec<u8>,
    /// Padded indexes set in `occupied` by the last tick.
    marked: Vec<usize>,
    closer: HashMap<Cell, Arc<Vec<u8>>>,
    /// Each agent's plane and the table it was made from (reused while the table is).
    agent_closer: Vec<(Arc<DistanceTable>, Arc<Vec<u8>>)>,
}

impl PaddedPlanes {
    fn padded_index(&self, c: Cell) -> usize {
        (c.row as usize + self.pad) * self.width + c.col as usize + self.pad
    }

    fn prepare(
        &mut self,
        map: &GridMap,
        version: u64,
        radius: usize,
        boundary: Boundary,
        positions: &[Cell],
    ) {
        let key = (version, radius, boundary, map.width(), map.height());
        if self.key != Some(key) {
            self.key = Some(key);
            self.pad = radius;
            self.width = map.width() as usize + 2 * radius;
            let rows = map.height() as usize + 2 * radius;
            let outside = (boundary == Boundary::Obstacle) as u8;
            self.blocked = vec![outside; self.width * rows];
            for (i, b) in map.blocked().iter().enumerate() {
                let c = map.cell(i);
                let k = self.padded_index(c);
                self.blocked[k] = *b as u8;
            }
            self.occupied = vec![0; self.width * rows];
            self.marked.clear();
            self.closer.clear();
            self.agent_closer.clear();
        }
        for k in self.marked.drain(..) {
            self.occupied[k] = 0;
        }
        for p in positions {
            let k = (p.row as usize + self.pad) * self.width + p.col as usize + self.pad;
            self.occupied[k] = 1;
            self.marked.push(k);
        }
    }

    fn closer_for(&mut self, map: &GridMap, table: &DistanceTable) -> Arc<Vec<u8>> {
        let (pad, width) = (self.pad, self.width);
        self.closer
            .entry(table.goal())
            .or_insert_with(|| {
                let rows = map.height() as usize + 2 * pad;
                let mut plane = vec![0u8; width * rows];
                let w = map.width() as usize;
                for (r, src) in table.closer_moves().chunks(w).enumerate() {
                    let start = (r + pad) * width + pad;
                    plane[start..start + w].copy_from_slice(src);
                }
                Arc::new(plane)
            })
            .clone()
    }
}

/// The observation buffer for explicit inputs (also used by tests and training data tools).
#[allow(clippy::too_many_arguments)]
pub fn fill_observations(
    fov: Fov,
    boundary: Boundary,
    map: &GridMap,
    grid_version: u64,
    index: &AgentIndex,
    tables: &[Arc<DistanceTable>],
    parallelism: &Parallelism,
    obs: &mut Observations,
) {
    let n = index.len();
    let l = fov.side() as usize;
    let per_agent = fov.observation_len();
    let slots = l * l - 1;
    obs.fov = fov;
    obs.data.resize(n * per_agent, 0.0);
    obs.planes
        .prepare(map, grid_version, l / 2, boundary, &index.positions);
    obs.planes.agent_closer.truncate(n);
    for (i, t) in tables.iter().enumerate() {
        let fresh = obs
            .planes
            .agent_closer
            .get(i)
            .is_none_or(|(have, _)| !Arc::ptr_eq(have, t));
        if fresh {
            let plane = obs.planes.closer_for(map, t);
            if i < obs.planes.agent_closer.len() {
                obs.planes.agent_closer[i] = (t.clone(), plane);
            } else {
                obs.planes.agent_closer.push((t.clone(), plane));
            }
        }
    }
    // Per-agent neighbour slots: the count, then up to l² − 1 ids, written in parallel.
    let mut scratch = std::mem::take(&mut obs.slots);
    if scratch.len() < n * (slots + 1) {
        scratch.resize(n * (slots + 1), 0);
    }
    let planes = &obs.planes;
    // Chunks of agents are independent, so any thread count gives the same buffers.
    const CHUNK_AGENTS: usize = 16;
    parallelism.for_each_chunk_pair_mut(
        &mut obs.data,
        CHUNK_AGENTS * per_agent,
        &mut scratch,
        CHUNK_AGENTS * (slots + 1),
        |chunk, out, neighbours| {
            for (k, (agent_out, slot)) in out
                .chunks_mut(per_agent)
                .zip(neighbours.chunks_mut(slots + 1))
                .enumerate()
            {
                let i = chunk * CHUNK_AGENTS + k;
                let window = Window {
                    planes,
                    closer: &planes.agent_closer[i].1,
                    corner: planes.padded_index(index.positions[i])
                        - planes.pad * planes.width
                        - planes.pad,
                };
                match l {
                    3 => window.write::<3, 9>(i, index, agent_out, slot),
                    5 => window.write::<5, 25>(i, index, agent_out, slot),
                    7 => window.write::<7, 49>(i, index, agent_out, slot),
                    9 => window.write::<9, 81>(i, index, agent_out, slot),
                    11 => window.write::<11, 121>(i, index, agent_out, slot),
                    _ => window.write_any(l, i, index, agent_out, slot),
                }
            }
        },
    );
    obs.offsets.clear();
    obs.offsets.push(0);
    obs.neighbours.clear();
    for i in 0..n {
        let slot = &mut scratch[i * (slots + 1)..(i + 1) * (slots + 1)];
        let count = slot[0] as usize;
        let ids = &mut slot[1..1 + count];
        ids.sort_unstable();
        obs.neighbours.extend_from_slice(ids);
        obs.offsets.push(obs.neighbours.len() as u32);
    }
    obs.slots = scratch;
}

/// One agent's window in the padded planes.
struct Window<'a> {
    planes: &'a PaddedPlanes,
    closer: &'a [u8],
    /// Padded index of the window's top-left cell.
    corner: usize,
}

impl Window<'_> {
    /// Side `L` and area `LL = L²` known at compile time: row copies and the widening loops
    /// have fixed lengths (no calls, and the loops vectorise).
    #[inline]
    fn write<const L: usize, const LL: usize>(
        &self,
        i: usize,
        index: &AgentIndex,
        out: &mut [f32],
        neighbours: &mut [u32],
    ) {
        let mut occupied = [0u8; LL];
        let mut blocked = [0u8; LL];
        let mut closer = [0u8; LL];
        let w = self.planes.width;
        for wr in 0..L {
            let src = self.corner + wr * w;
            let dst = wr * L;
            occupied[dst..dst + L].copy_from_slice(&self.planes.occupied[src..src + L]);
            blocked[dst..dst + L].copy_from_slice(&self.planes.blocked[src..src + L]);
            closer[dst..dst + L].copy_from_slice(&self.closer[src..src + L]);
        }
        occupied[LL / 2] = 0;
        let (ch_agents, rest) = out.split_at_mut(LL);
        let (ch_obst, rest) = rest.split_at_mut(LL);
        let (ch_up, rest) = rest.split_at_mut(LL);
        let (ch_down, rest) = rest.split_at_mut(LL);
        let (ch_left, rest) = rest.split_at_mut(LL);
        let ch_right = &mut rest[..LL];
        widen_fixed::<LL>(ch_agents, &occupied, 0);
        widen_fixed::<LL>(ch_obst, &blocked, 0);
        widen_fixed::<LL>(ch_up, &closer, 0);
        widen_fixed::<LL>(ch_down, &closer, 1);
        widen_fixed::<LL>(ch_left, &closer, 2);
        widen_fixed::<LL>(ch_right, &closer, 3);
        self.list_neighbours(L, i, index, &occupied, neighbours);
    }

    /// Any odd side, with per-thread scratch planes.
    fn write_any(
        &self,
        l: usize,
        i: usize,
        index: &AgentIndex,
        out: &mut [f32],
        neighbours: &mut [u32],
    ) {
        thread_local! {
            static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        let ll = l * l;
        SCRATCH.with_borrow_mut(|scratch| {
            scratch.resize(3 * ll, 0);
            let (occupied, rest) = scratch.split_at_mut(ll);
            let (blocked, closer) = rest.split_at_mut(ll);
            let w = self.planes.width;
            for wr in 0..l {
                let src = self.corner + wr * w;
                let dst = wr * l;
                occupied[dst..dst + l].copy_from_slice(&self.planes.occupied[src..src + l]);
                blocked[dst..dst + l].copy_from_slice(&self.planes.blocked[src..src + l]);
                closer[dst..dst + l].copy_from_slice(&self.closer[src..src + l]);
            }
            occupied[ll / 2] = 0;
            let (ch_agents, rest) = out.split_at_mut(ll);
            let (ch_obst, rest) = rest.split_at_mut(ll);
            let (ch_up, rest) = rest.split_at_mut(ll);
            let (ch_down, rest) = rest.split_at_mut(ll);
            let (ch_left, ch_right) = rest.split_at_mut(ll);
            widen(ch_agents, occupied, 0);
            widen(ch_obst, blocked, 0);
            widen(ch_up, closer, 0);
            widen(ch_down, closer, 1);
            widen(ch_left, closer, 2);
            widen(ch_right, closer, 3);
            self.list_neighbours(l, i, index, occupied, neighbours);
        });
    }

    /// Lists the agents in the window (ids in scan order; the agent itself is not marked).
    #[inline(always)]
    fn list_neighbours(
        &self,
        l: usize,
        i: usize,
        index: &AgentIndex,
        occupied: &[u8],
        neighbours: &mut [u32],
    ) {
        // Neighbours: look up ids only for occupied cells, eight cells (one u64) at a time.
        let mut found = 0usize;
        let r = l / 2;
        let p = index.positions[i];
        let map_width = self.planes.width - 2 * self.planes.pad;
        let words = occupied.chunks_exact(8);
        let tail = words.remainder();
        let mut last = [0u8; 8];
        for (k, b) in tail.iter().enumerate() {
            last[k] = *b;
        }
        let tail_word = u64::from_le_bytes(last);
        for (c8, mut bits) in words
            .map(|w| u64::from_le_bytes(w.try_into().expect("8 bytes")))
            .chain(std::iter::once(tail_word))
            .enumerate()
        {
            while bits != 0 {
                let cell = c8 * 8 + (bits.trailing_zeros() / 8) as usize;
                bits &= !(0xFFu64 << ((bits.trailing_zeros() / 8) * 8));
                let (wr, wc) = (cell / l, cell % l);
                let row = p.row as usize + wr - r;
                let col = p.col as usize + wc - r;
                found += 1;
                neighbours[found] = index.cell_agent[row * map_width + col];
            }
        }
        neighbours[0] = found as u32;
    }
}

/// [`widen`] with the length known at compile time (unrolled and vectorised).
#[inline(always)]
fn widen_fixed<const LL: usize>(out: &mut [f32], bits: &[u8; LL], shift: u32) {
    let out: &mut [f32; LL] = out.try_into().expect("a channel has LL cells");
    for k in 0..LL {
        out[k] = f32::from_bits((((bits[k] as u32) >> shift) & 1).wrapping_neg() & 0x3F80_0000);
    }
}

/// `out[k] = bit `shift` of `bits[k]`, as 0.0 or 1.0 (built from the float's bits, no
/// int → float conversion, so the loop vectorises).
#[inline(always)]
fn widen(out: &mut [f32], bits: &[u8], shift: u32) {
    for (o, b) in out.iter_mut().zip(bits) {
        *o = f32::from_bits((((*b as u32) >> shift) & 1).wrapping_neg() & 0x3F80_0000);
    }
}
