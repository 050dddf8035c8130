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
    obs.fov = fov;
    obs.data.resize(n * per_agent, 0.0);
    // Chunks of agents are independent, so any thread count gives the same buffer.
    const CHUNK_AGENTS: usize = 16;
    parallelism.for_each_chunk_mut(&mut obs.data, CHUNK_AGENTS * per_agent, |chunk, out| {
        for (k, agent_out) in out.chunks_mut(per_agent).enumerate() {
            let i = chunk * CHUNK_AGENTS + k;
            write_agent(i, l, boundary, map, index, &tables[i], agent_out);
        }
    });
    obs.offsets.clear();
    obs.neighbours.clear();
    obs.offsets.push(0);
    let r = (l / 2) as i32;
    let w = map.width() as i32;
    let h = map.height() as i32;
    for i in 0..n {
        let p = index.positions[i];
        let start = obs.neighbours.len();
        for row in (p.row - r).max(0)..=(p.row + r).min(h - 1) {
            let base = (row * w) as usize;
            for col in (p.col - r).max(0)..=(p.col + r).min(w - 1) {
                let a = index.cell_agent[base + col as usize];
                if a != AgentIndex::NONE && a as usize != i {
                    obs.neighbours.push(a);
                }
            }
        }
        obs.neighbours[start..].sort_unstable();
        obs.offsets.push(obs.neighbours.len() as u32);
    }
}

#[inline]
fn write_agent(
    i: usize,
    l: usize,
    boundary: Boundary,
    map: &GridMap,
    index: &AgentIndex,
    table: &DistanceTable,
    out: &mut [f32],
) {
    let ll = l * l;
    let r = (l / 2) as i32;
    let p = index.positions[i];
    let w = map.width() as i32;
    let h = map.height() as i32;
    let blocked = map.blocked();
    let dist = table.as_slice();
    let outside_obstacle = if boundary == Boundary::Obstacle {
        1.0
    } else {
        0.0
    };
    // Interior windows (window plus a one-cell margin inside the map) skip bounds checks.
    let interior = p.row - r >= 1 && p.col - r >= 1 && p.row + r < h - 1 && p.col + r < w - 1;
    let (ch_agents, rest) = out.split_at_mut(ll);
    let (ch_obst, rest) = rest.split_at_mut(ll);
    let (ch_up, rest) = rest.split_at_mut(ll);
    let (ch_down, rest) = rest.split_at_mut(ll);
    let (ch_left, ch_right) = rest.split_at_mut(ll);
    let wu = w as usize;
    for wr in 0..l {
        let row = p.row - r + wr as i32;
        for wc in 0..l {
            let col = p.col - r + wc as i32;
            let k = wr * l + wc;
            let inside = interior || (row >= 0 && col >= 0 && row < h && col < w);
            if !inside {
                ch_agents[k] = 0.0;
                ch_obst[k] = outside_obstacle;
                ch_up[k] = 0.0;
                ch_down[k] = 0.0;
                ch_left[k] = 0.0;
                ch_right[k] = 0.0;
                continue;
            }
            let c = row as usize * wu + col as usize;
            let a = index.cell_agent[c];
            ch_agents[k] = (a != AgentIndex::NONE && a as usize != i) as u8 as f32;
            let b = blocked[c];
            ch_obst[k] = b as u8 as f32;
            if b {
                ch_up[k] = 0.0;
                ch_down[k] = 0.0;
                ch_left[k] = 0.0;
                ch_right[k] = 0.0;
                continue;
            }
            let d = dist[c];
            let (up, down, left, right) = if interior {
                (dist[c - wu], dist[c + wu], dist[c - 1], dist[c + 1])
            } else {
                (
                    if row > 0 { dist[c - wu] } else { UNREACHABLE },
                    if row + 1 < h {
                        dist[c + wu]
                    } else {
                        UNREACHABLE
                    },
                    if col > 0 { dist[c - 1] } else { UNREACHABLE },
                    if col + 1 < w {
                        dist[c + 1]
                    } else {
                        UNREACHABLE
                    },
                )
            };
            ch_up[k] = (up < d) as u8 as f32;
            ch_down[k] = (down < d) as u8 as f32;
            ch_left[k] = (left < d) as u8 as f32;
            ch_right[k] = (right < d) as u8 as f32;
        }
    }
}
