//! Sense stage: builds every agent's l×l observation into one contiguous
//! [agents × 6 × l × l] byte buffer (channels: other agents, obstacles, then the four
//! heuristic channels up, down, left, right — 1 where that move lowers the shortest-path
//! distance to the agent's goal; the DCC/DHC observation), and, for policies that ask
//! ([`ObservationConfig::neighbour_lists`]), each agent's neighbour list (the agents inside
//! its window), without per-agent allocation.

use std::collections::HashMap;
use std::sync::Arc;

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;

/// The observation buffer and the neighbour lists, by agent id.
#[derive(Resource, Clone, Debug, Default)]
pub struct Observations {
    /// Window side l.
    pub fov: Fov,
    /// Agents × 6 × l × l values in {0, 1} as bytes, row-major per channel (a quarter of
    /// the memory traffic of floats; the DCC encoder widens them while it reorders its
    /// input, and [`Observations::agent_f32`] gives floats to any other consumer).
    pub data: Vec<u8>,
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

    /// Agent `i`'s observation, one byte (0 or 1) per value.
    pub fn agent(&self, i: usize) -> &[u8] {
        let n = self.agent_len();
        &self.data[i * n..(i + 1) * n]
    }

    /// Agent `i`'s observation as floats (0.0 or 1.0), written into `out`
    /// ([`Observations::agent_len`] values).
    pub fn agent_f32(&self, i: usize, out: &mut [f32]) {
        for (o, &v) in out.iter_mut().zip(self.agent(i)) {
            *o = v as f32;
        }
    }

    /// Agent `i`'s neighbours (agents in its window, ascending ids, itself excluded); empty
    /// unless neighbour lists were asked for.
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
            neighbour_lists: false,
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
        config.neighbour_lists,
        &parallelism,
        obs,
    );
}

/// Builds [`Observations`] for the state the last tick left (between ticks, after
/// [`Sim::refresh_indexes`]): what an environment hands a learner after a step, where the
/// tick's own Sense stage shows the state before it. Needs the [`ObservationPlugin`]'s
/// resources; the buffer is the same as the next tick's Sense stage would build.
pub fn observe_between_ticks(sim: &mut Sim) -> Result<(), String> {
    sim.refresh_indexes();
    sim.world_mut()
        .run_system_cached(build_observations)
        .map_err(|e| format!("observations need the ObservationPlugin: {e}"))
}

/// Byte planes of the map padded by the window radius, so every window is a plain block
/// copy: blocked cells (the boundary's value outside), occupied cells (rewritten each tick),
/// and each goal's static plane (the blocked cells and the goal's closer-move bits), cached per
/// goal until the grid changes.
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
    /// Static planes by goal.
    static_planes: HashMap<Cell, Arc<[u8]>>,
    /// Each agent's plane and the table it was made from (reused while the table is).
    agent_planes: Vec<(Arc<DistanceTable>, Arc<[u8]>)>,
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
            self.static_planes.clear();
            self.agent_planes.clear();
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

    /// The goal's static plane: bit 0 the blocked plane (the boundary's value outside the
    /// map), bits 1–4 the closer moves up, down, left, right (0 outside). One plane holds
    /// five of the six channels, so a window is two row copies per row, not three.
    fn static_plane(&mut self, map: &GridMap, table: &DistanceTable) -> Arc<[u8]> {
        let (pad, width) = (self.pad, self.width);
        let blocked = &self.blocked;
        self.static_planes
            .entry(table.goal())
            .or_insert_with(|| {
                let mut plane = blocked.clone();
                let w = map.width() as usize;
                for (r, src) in table.closer_moves().chunks(w).enumerate() {
                    let start = (r + pad) * width + pad;
                    for (p, &m) in plane[start..start + w].iter_mut().zip(src) {
                        *p |= m << 1;
                    }
                }
                Arc::from(plane)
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
    neighbour_lists: bool,
    parallelism: &Parallelism,
    obs: &mut Observations,
) {
    let n = index.len();
    let l = fov.side() as usize;
    let per_agent = fov.observation_len();
    let slots = l * l - 1;
    obs.fov = fov;
    obs.data.resize(n * per_agent, 0);
    obs.planes
        .prepare(map, grid_version, l / 2, boundary, &index.positions);
    obs.planes.agent_planes.truncate(n);
    for (i, t) in tables.iter().enumerate() {
        let fresh = obs
            .planes
            .agent_planes
            .get(i)
            .is_none_or(|(have, _)| !Arc::ptr_eq(have, t));
        if fresh {
            let plane = obs.planes.static_plane(map, t);
            if i < obs.planes.agent_planes.len() {
                obs.planes.agent_planes[i] = (t.clone(), plane);
            } else {
                obs.planes.agent_planes.push((t.clone(), plane));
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
                let window = Window::of(planes, index, i, neighbour_lists);
                match l {
                    3 => window.write::<3, 9>(i, index, agent_out, slot),
                    5 => window.write::<5, 25>(i, index, agent_out, slot),
                    7 => window.write::<7, 49>(i, index, agent_out, slot),
                    9 => window.write::<9, 81>(i, index, agent_out, slot),
                    11 => window.write::<11, 121>(i, index, agent_out, slot),
                    _ => window.write_any(l, i, index, agent_out, slot),
                }
                let count = slot[0] as usize;
                sort_ids(&mut slot[1..1 + count]);
            }
        },
    );
    obs.offsets.clear();
    obs.offsets.push(0);
    obs.neighbours.clear();
    for slot in scratch[..n * (slots + 1)].chunks_exact(slots + 1) {
        let count = slot[0] as usize;
        obs.neighbours.extend_from_slice(&slot[1..1 + count]);
        obs.offsets.push(obs.neighbours.len() as u32);
    }
    obs.slots = scratch;
}

/// Sorts a window's neighbour ids (distinct, usually a few) in place. Up to 16 ids are
/// placed by rank (each id's position is the number of smaller ids), which has no
/// data-dependent branch: the ids arrive in scan order, so a comparison sort's branches
/// would be mispredicted about half the time.
#[inline]
fn sort_ids(ids: &mut [u32]) {
    const RANKED: usize = 16;
    let n = ids.len();
    if n > RANKED {
        ids.sort_unstable();
        return;
    }
    let mut copy = [u32::MAX; RANKED];
    copy[..n].copy_from_slice(ids);
    for &v in &copy[..n] {
        let rank: usize = copy.iter().map(|&u| (u < v) as usize).sum();
        ids[rank] = v;
    }
}

/// One agent's window in the padded planes.
struct Window<'a> {
    planes: &'a PaddedPlanes,
    /// The agent's static plane.
    plane: &'a [u8],
    /// Padded index of the window's top-left cell.
    corner: usize,
    /// Whether to list the agents in the window.
    lists: bool,
}

impl<'a> Window<'a> {
    /// Agent `i`'s window.
    #[inline]
    fn of(planes: &'a PaddedPlanes, index: &AgentIndex, i: usize, lists: bool) -> Self {
        Window {
            planes,
            plane: &planes.agent_planes[i].1,
            corner: planes.padded_index(index.positions[i])
                - planes.pad * planes.width
                - planes.pad,
            lists,
        }
    }

    /// Side `L` and area `LL = L²` known at compile time: the row copies and the bit
    /// loops have fixed lengths (no calls, and the loops vectorise). The occupancy rows are
    /// copied straight into channel 0; the five other channels are the bits of the goal's
    /// static plane.
    #[inline]
    fn write<const L: usize, const LL: usize>(
        &self,
        i: usize,
        index: &AgentIndex,
        out: &mut [u8],
        neighbours: &mut [u32],
    ) {
        let (ch_agents, rest) = out.split_at_mut(LL);
        let ch_agents: &mut [u8; LL] = ch_agents.try_into().expect("a channel has LL cells");
        let mut statics = [0u8; LL];
        let w = self.planes.width;
        let span = (L - 1) * w + L;
        let occupied = &self.planes.occupied[self.corner..self.corner + span];
        let plane = &self.plane[self.corner..self.corner + span];
        for wr in 0..L {
            let (src, dst) = (wr * w, wr * L);
            ch_agents[dst..dst + L].copy_from_slice(&occupied[src..src + L]);
            statics[dst..dst + L].copy_from_slice(&plane[src..src + L]);
        }
        ch_agents[LL / 2] = 0;
        for (bit, ch) in rest.chunks_exact_mut(LL).take(5).enumerate() {
            let ch: &mut [u8; LL] = ch.try_into().expect("a channel has LL cells");
            for k in 0..LL {
                ch[k] = (statics[k] >> bit) & 1;
            }
        }
        self.list_neighbours(L, i, index, ch_agents, neighbours);
    }

    /// Any odd side, with per-thread scratch for the static plane's window.
    fn write_any(
        &self,
        l: usize,
        i: usize,
        index: &AgentIndex,
        out: &mut [u8],
        neighbours: &mut [u32],
    ) {
        thread_local! {
            static SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        let ll = l * l;
        SCRATCH.with_borrow_mut(|statics| {
            statics.resize(ll, 0);
            let (ch_agents, rest) = out.split_at_mut(ll);
            let w = self.planes.width;
            for wr in 0..l {
                let src = self.corner + wr * w;
                let dst = wr * l;
                ch_agents[dst..dst + l].copy_from_slice(&self.planes.occupied[src..src + l]);
                statics[dst..dst + l].copy_from_slice(&self.plane[src..src + l]);
            }
            ch_agents[ll / 2] = 0;
            for (bit, ch) in rest.chunks_exact_mut(ll).take(5).enumerate() {
                for (o, &b) in ch.iter_mut().zip(statics.iter()) {
                    *o = (b >> bit) & 1;
                }
            }
            self.list_neighbours(l, i, index, ch_agents, neighbours);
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
        if !self.lists {
            neighbours[0] = 0;
            return;
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Three agents on an open 12×12 map: 0 and 1 see each other, 2 is out of their windows.
    fn fill(lists: bool, threads: usize) -> Observations {
        let map = GridMap::new(12, 12);
        let positions = vec![Cell::new(2, 2), Cell::new(4, 5), Cell::new(11, 11)];
        let goals = vec![Cell::new(9, 9), Cell::new(0, 0), Cell::new(2, 2)];
        let mut cell_agent = vec![AgentIndex::NONE; 144];
        for (i, p) in positions.iter().enumerate() {
            cell_agent[map.index(*p)] = i as u32;
        }
        let tables: Vec<Arc<DistanceTable>> = goals
            .iter()
            .map(|&g| Arc::new(DistanceTable::compute(&map, g)))
            .collect();
        let index = AgentIndex {
            entities: Vec::new(),
            positions,
            goals,
            cell_agent,
        };
        let mut obs = Observations::default();
        let par = Parallelism::with_threads(threads);
        fill_observations(
            Fov::DEFAULT,
            Boundary::Obstacle,
            &map,
            0,
            &index,
            &tables,
            lists,
            &par,
            &mut obs,
        );
        obs
    }

    #[test]
    fn neighbour_lists_are_listed_only_when_asked_and_change_nothing_else() {
        let with = fill(true, 2);
        assert_eq!(with.neighbours_of(0), &[1]);
        assert_eq!(with.neighbours_of(1), &[0]);
        assert!(with.neighbours_of(2).is_empty());
        let without = fill(false, 1);
        assert!((0..3).all(|i| without.neighbours_of(i).is_empty()));
        assert_eq!(with.data, without.data);
        // Bytes 0/1; agent 1 in channel 0 of agent 0's window (2 rows down, 3 right of the
        // centre), the boundary as obstacles in channel 1, and floats on request.
        let l = Fov::DEFAULT.side() as usize;
        let (r, c) = (l / 2 + 2, l / 2 + 3);
        assert_eq!(with.agent(0)[r * l + c], 1);
        assert!(with.data.iter().all(|&v| v <= 1));
        assert_eq!(
            with.agent(0)[l * l],
            1,
            "the corner outside the map is blocked"
        );
        let mut floats = vec![0.0; with.agent_len()];
        with.agent_f32(0, &mut floats);
        assert!(
            floats
                .iter()
                .zip(with.agent(0))
                .all(|(&f, &b)| f == b as f32)
        );
    }
}
