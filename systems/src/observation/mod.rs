//! Sense stage: builds every agent's l×l observation into one contiguous
//! [agents × 6 × l × l] buffer (channels: other agents, obstacles, then the four heuristic
//! channels up, down, left, right — 1 where that move lowers the shortest-path distance to
//! the agent's goal; the DCC/DHC observation), and each agent's neighbour list (the agents
//! inside its window), without per-agent allocation.

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;

/// Observation channels, in buffer order.
pub const CHANNELS: usize = 6;

/// The observation buffer and the neighbour lists, by agent id.
#[derive(Resource, Clone, Debug, Default)]
pub struct Observations {
    /// Window side l.
    pub fov: u32,
    /// Agents × 6 × l × l values in {0, 1}, row-major per channel.
    pub data: Vec<f32>,
    /// Neighbour list of agent i: `neighbours[offsets[i]..offsets[i + 1]]`, ascending ids.
    pub neighbours: Vec<u32>,
    /// Offsets into `neighbours` (agents + 1 entries).
    pub offsets: Vec<u32>,
    /// Per-agent neighbour slots filled in parallel, then compacted into `neighbours`.
    slots: Vec<u32>,
}

impl Observations {
    /// Values per agent (6 × l × l).
    pub fn agent_len(&self) -> usize {
        CHANNELS * (self.fov * self.fov) as usize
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
        &index,
        &distances.tables,
        &parallelism,
        obs,
    );
}

/// The observation buffer for explicit inputs (also used by tests and training data tools).
pub fn fill_observations(
    fov: u32,
    boundary: Boundary,
    map: &GridMap,
    index: &AgentIndex,
    tables: &[std::sync::Arc<DistanceTable>],
    parallelism: &Parallelism,
    obs: &mut Observations,
) {
    let n = index.len();
    let l = fov as usize;
    let per_agent = CHANNELS * l * l;
    let slots = l * l - 1;
    obs.fov = fov;
    obs.data.resize(n * per_agent, 0.0);
    // Per-agent neighbour slots: the count, then up to l² − 1 ids, written in parallel.
    let mut scratch = std::mem::take(&mut obs.slots);
    if scratch.len() < n * (slots + 1) {
        scratch.resize(n * (slots + 1), 0);
    }
    // Chunks of agents are independent, so any thread count gives the same buffers.
    const CHUNK_AGENTS: usize = 16;
    parallelism.for_each_chunk_pair_mut(
        &mut obs.data,
        CHUNK_AGENTS * per_agent,
        &mut scratch,
        CHUNK_AGENTS * (slots + 1),
        |chunk, out, neighbours| {
            for (k, (agent_out, slot)) in out.chunks_mut(per_agent).zip(neighbours.chunks_mut(slots + 1)).enumerate() {
                let i = chunk * CHUNK_AGENTS + k;
                let written = match l {
                    3 => write_interior::<3>(i, map, index, &tables[i], agent_out, slot),
                    5 => write_interior::<5>(i, map, index, &tables[i], agent_out, slot),
                    7 => write_interior::<7>(i, map, index, &tables[i], agent_out, slot),
                    9 => write_interior::<9>(i, map, index, &tables[i], agent_out, slot),
                    11 => write_interior::<11>(i, map, index, &tables[i], agent_out, slot),
                    _ => false,
                };
                if !written {
                    write_agent(i, l, boundary, map, index, &tables[i], agent_out, slot);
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

/// 1.0 for bit 1 and 0.0 for bit 0, by building the float's bits (no int → float conversion,
/// which is slow and blocks vectorisation).
#[inline(always)]
fn one_if(bit: u32) -> f32 {
    f32::from_bits(bit.wrapping_neg() & 0x3F80_0000)
}

/// The fast path for a window that lies wholly inside the map, with the side `L` known at
/// compile time so that every row loop is unrolled; returns false (writing nothing) when the
/// window crosses the map's edge.
#[inline]
fn write_interior<const L: usize>(
    i: usize,
    map: &GridMap,
    index: &AgentIndex,
    table: &DistanceTable,
    out: &mut [f32],
    neighbours: &mut [u32],
) -> bool {
    let r = (L / 2) as i32;
    let p = index.positions[i];
    let (w, h) = (map.width() as i32, map.height() as i32);
    if p.row - r < 0 || p.col - r < 0 || p.row + r >= h || p.col + r >= w {
        return false;
    }
    let ll = L * L;
    let (ch_agents, rest) = out.split_at_mut(ll);
    let (ch_obst, rest) = rest.split_at_mut(ll);
    let (ch_up, rest) = rest.split_at_mut(ll);
    let (ch_down, rest) = rest.split_at_mut(ll);
    let (ch_left, rest) = rest.split_at_mut(ll);
    let ch_right = &mut rest[..ll];
    let (blocked, closer, cell_agent) = (map.blocked(), table.closer_moves(), &index.cell_agent);
    let mut found = 0usize;
    for wr in 0..L {
        let start = ((p.row - r + wr as i32) * w + p.col - r) as usize;
        let k = wr * L;
        let ca: &[u32; L] = cell_agent[start..start + L].try_into().expect("L cells");
        let bl: &[bool; L] = blocked[start..start + L].try_into().expect("L cells");
        let cl: &[u8; L] = closer[start..start + L].try_into().expect("L cells");
        let oa: &mut [f32; L] = (&mut ch_agents[k..k + L]).try_into().expect("L cells");
        let ob: &mut [f32; L] = (&mut ch_obst[k..k + L]).try_into().expect("L cells");
        let ou: &mut [f32; L] = (&mut ch_up[k..k + L]).try_into().expect("L cells");
        let od: &mut [f32; L] = (&mut ch_down[k..k + L]).try_into().expect("L cells");
        let ol: &mut [f32; L] = (&mut ch_left[k..k + L]).try_into().expect("L cells");
        let or: &mut [f32; L] = (&mut ch_right[k..k + L]).try_into().expect("L cells");
        for c in 0..L {
            oa[c] = one_if((ca[c] != AgentIndex::NONE) as u32);
            ob[c] = one_if(bl[c] as u32);
            let m = cl[c] as u32;
            ou[c] = one_if(m & 1);
            od[c] = one_if((m >> 1) & 1);
            ol[c] = one_if((m >> 2) & 1);
            or[c] = one_if((m >> 3) & 1);
        }
        for a in ca {
            if *a != AgentIndex::NONE && *a as usize != i {
                found += 1;
                neighbours[found] = *a;
            }
        }
    }
    ch_agents[(L / 2) * L + L / 2] = 0.0;
    neighbours[0] = found as u32;
    true
}

thread_local! {
    /// Per-thread gather planes (agents, blocked, closer moves), reused across agents and ticks.
    static WINDOW_SCRATCH: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Writes agent `i`'s six channels and its neighbour slot (count, then ids in scan order).
/// The window is first gathered row by row into small byte planes (rows clipped to the map
/// once, outside cells set to the boundary's values), then widened to f32 channel by channel
/// in long loops that vectorise.
#[allow(clippy::too_many_arguments)]
#[inline]
fn write_agent(
    i: usize,
    l: usize,
    boundary: Boundary,
    map: &GridMap,
    index: &AgentIndex,
    table: &DistanceTable,
    out: &mut [f32],
    neighbours: &mut [u32],
) {
    let ll = l * l;
    WINDOW_SCRATCH.with_borrow_mut(|scratch| {
        if scratch.len() < 3 * ll {
            scratch.resize(3 * ll, 0);
        }
        let (agents, rest) = scratch.split_at_mut(ll);
        let (blocked, rest) = rest.split_at_mut(ll);
        let closer = &mut rest[..ll];
        gather_window(i, l, boundary, map, index, table, agents, blocked, closer, neighbours);
        widen_channels(ll, agents, blocked, closer, out);
    });
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn gather_window(
    i: usize,
    l: usize,
    boundary: Boundary,
    map: &GridMap,
    index: &AgentIndex,
    table: &DistanceTable,
    agents: &mut [u8],
    blocked: &mut [u8],
    closer: &mut [u8],
    neighbours: &mut [u32],
) {
    let r = (l / 2) as i32;
    let p = index.positions[i];
    let w = map.width() as i32;
    let h = map.height() as i32;
    let map_blocked = map.blocked();
    let map_closer = table.closer_moves();
    let cell_agent = &index.cell_agent;
    let outside = (boundary == Boundary::Obstacle) as u8;
    let col0 = p.col - r;
    // Window columns inside the map: [lo, hi).
    let lo = (-col0).clamp(0, l as i32) as usize;
    let hi = ((w - col0).clamp(0, l as i32) as usize).max(lo);
    let mut found = 0usize;
    for wr in 0..l {
        let row = p.row - r + wr as i32;
        let k0 = wr * l;
        let (in_lo, in_hi) = if row >= 0 && row < h { (lo, hi) } else { (l, l) };
        for k in (k0..k0 + in_lo).chain(k0 + in_hi..k0 + l) {
            agents[k] = 0;
            blocked[k] = outside;
            closer[k] = 0;
        }
        if in_lo >= in_hi {
            continue;
        }
        let start = (row * w + col0 + in_lo as i32) as usize;
        let len = in_hi - in_lo;
        let (ka, kb) = (k0 + in_lo, k0 + in_hi);
        // One loop over the three planes (separate short copies would become memcpy calls).
        for ((((oa, ob), oc), a), (b, c)) in agents[ka..kb]
            .iter_mut()
            .zip(blocked[ka..kb].iter_mut())
            .zip(closer[ka..kb].iter_mut())
            .zip(&cell_agent[start..start + len])
            .zip(map_blocked[start..start + len].iter().zip(&map_closer[start..start + len]))
        {
            let other = *a != AgentIndex::NONE && *a as usize != i;
            *oa = other as u8;
            *ob = *b as u8;
            *oc = *c;
            if other {
                found += 1;
                neighbours[found] = *a;
            }
        }
    }
    neighbours[0] = found as u32;
}

#[inline]
fn widen_channels(ll: usize, agents: &[u8], blocked: &[u8], closer: &[u8], out: &mut [f32]) {
    let (ch_agents, rest) = out.split_at_mut(ll);
    let (ch_obst, rest) = rest.split_at_mut(ll);
    let (ch_up, rest) = rest.split_at_mut(ll);
    let (ch_down, rest) = rest.split_at_mut(ll);
    let (ch_left, ch_right) = rest.split_at_mut(ll);
    for (o, v) in ch_agents.iter_mut().zip(agents) {
        *o = *v as f32;
    }
    for (o, v) in ch_obst.iter_mut().zip(blocked) {
        *o = *v as f32;
    }
    for (o, v) in ch_up.iter_mut().zip(closer) {
        *o = (*v & 1) as f32;
    }
    for (o, v) in ch_down.iter_mut().zip(closer) {
        *o = ((*v >> 1) & 1) as f32;
    }
    for (o, v) in ch_left.iter_mut().zip(closer) {
        *o = ((*v >> 2) & 1) as f32;
    }
    for (o, v) in ch_right.iter_mut().zip(closer) {
        *o = ((*v >> 3) & 1) as f32;
    }
}
