//! Resources: singleton state. Settings (`*Config`), indexes derived from the entities
//! (occupancy grid, agent index), and the per-tick exchange buffers between system sets
//! (actions chosen in Decide, rewards written in Move).

use bevy_ecs::prelude::*;
use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::grid::{Action, Cell, GridMap};

/// Blocked/free cells rasterised from the obstacle entities. `version` increases whenever it
/// is rebuilt, so caches keyed on it (distance tables) know when to recompute.
#[derive(Resource, Clone, Debug)]
pub struct OccupancyGrid {
    /// The rasterised map.
    pub map: GridMap,
    /// Rebuild counter.
    pub version: u64,
}

/// Advances whenever an obstacle entity is inserted, replaced or removed (component hooks on
/// [`Obstacle`](crate::components::Obstacle)). Systems that derive data from the obstacles
/// rebuild when it differs from the value they last saw.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ObstacleEpoch(pub u64);

/// Entities and positions of all agents, by [`AgentId`](crate::components::AgentId), rebuilt
/// every tick in `Sync` from the components (the source of truth).
#[derive(Resource, Clone, Debug, Default)]
pub struct AgentIndex {
    /// Agent entity of each id.
    pub entities: Vec<Entity>,
    /// Current cell of each agent.
    pub positions: Vec<Cell>,
    /// Goal cell of each agent.
    pub goals: Vec<Cell>,
    /// Row-major cell → agent id, [`AgentIndex::NONE`] where no agent stands.
    pub cell_agent: Vec<u32>,
}

impl AgentIndex {
    /// Marker of an empty cell in `cell_agent`.
    pub const NONE: u32 = u32::MAX;

    /// Number of agents.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when there are no agents.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// The action of each agent for this tick, written in `Decide`, read in `Move`.
#[derive(Resource, Clone, Debug, Default)]
pub struct Actions(pub Vec<Action>);

/// What the grid rules did to each agent in the last tick, written in `Move`.
#[derive(Resource, Clone, Debug, Default)]
pub struct StepOutcome {
    /// Reward of each agent.
    pub rewards: Vec<f32>,
    /// Whether each agent's move was reverted (a grid collision).
    pub reverted: Vec<bool>,
    /// Cell of each agent before the tick.
    pub from: Vec<Cell>,
}

/// Reward of each step event (the thesis's Table 2.1 by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardTable {
    /// Taking a move action (also when the episode does not end).
    #[serde(rename = "move")]
    pub step: f32,
    /// Staying on the goal.
    pub stay_on_goal: f32,
    /// Staying off the goal.
    pub stay_off_goal: f32,
    /// A move reverted by the rules (map edge, obstacle, swap, vertex conflict).
    pub collision: f32,
    /// Every agent's reward in the tick where all agents stand on their goals.
    pub finish: f32,
}

impl Default for RewardTable {
    fn default() -> Self {
        Self {
            step: -0.075,
            stay_on_goal: 0.0,
            stay_off_goal: -0.075,
            collision: -5.0,
            finish: 3.0,
        }
    }
}

/// Episode rules.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct EpisodeConfig {
    /// The episode ends after this many ticks at the latest.
    pub max_steps: u32,
    /// What else ends it.
    pub end: EpisodeEnd,
    /// The reward of each kind of step (thesis Table 2.1 unless the scene sets its own).
    pub rewards: RewardTable,
}

/// What ends an episode before its tick budget (`max_steps`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum EpisodeEnd {
    /// All agents standing on their goals at once (one-shot MAPF).
    #[default]
    AllOnGoals,
    /// Nothing: the episode runs its whole budget (lifelong goals).
    TickBudget,
    /// The share of the building's surface the fleet's map covers reaching this fraction
    /// (an exploration mission decides it; see docs/fleet.md).
    Coverage(f64),
}

/// Where goals come from once the episode runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum GoalSource {
    /// Each agent keeps the goal it starts with (one-shot MAPF).
    #[default]
    Fixed,
    /// An agent that reaches its goal is given a new one, uniform over the other free cells
    /// it can reach, from its own seeded stream (lifelong MAPF; `systems::goals`).
    Lifelong,
}

/// Where the episode stands.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct EpisodeState {
    /// Ticks completed.
    pub tick: u32,
    /// True once the episode has ended (solved or out of steps).
    pub done: bool,
    /// True when all agents stood on their goals at once.
    pub solved: bool,
    /// True once the episode's own end (`EpisodeEnd::Coverage`) was reached, set by the plugin
    /// that measures it.
    pub target_reached: bool,
}

/// Simulated time.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SimClock {
    /// Length of one tick, nanoseconds.
    pub tick_ns: u64,
    /// Simulated time at the start of the current tick, nanoseconds.
    pub time_ns: u64,
}

/// What the observation window shows outside the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Boundary {
    /// Outside cells are obstacles (the safe default).
    #[default]
    Obstacle,
    /// Outside cells are 0 in every channel (the reference DCC environment).
    Free,
}

/// Settings of the observation builder.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct ObservationConfig {
    /// Window side l.
    pub fov: crate::fov::Fov,
    /// Outside-map cells.
    pub boundary: Boundary,
    /// Whether observations are built each tick (policies that need them turn this on).
    pub enabled: bool,
    /// Whether the Sense stage also lists each agent's neighbours (the agents in its window,
    /// DCC's communication candidates); off, every list is empty and the tick does not pay
    /// for them.
    pub neighbour_lists: bool,
}

/// Geometry of the world: the grid's size in metres and the room's height.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct WorldConfig {
    /// Side of one grid cell, metres.
    pub cell_size: f32,
    /// Number of map rows (for the row ↔ y conversion).
    pub rows: u32,
    /// Height of the ceiling above the floor, metres.
    pub room_height: f32,
}

impl WorldConfig {
    /// Centre of `cell` in the world frame (x = col, y = rows − 1 − row, times the cell size),
    /// metres.
    pub fn cell_center(&self, cell: Cell) -> Vec2 {
        Vec2::new(
            (cell.col as f32 + 0.5) * self.cell_size,
            (self.rows as f32 - cell.row as f32 - 0.5) * self.cell_size,
        )
    }

    /// The cell containing world point `p` (metres); may lie outside the map.
    pub fn cell_at(&self, p: Vec2) -> Cell {
        let col = (p.x / self.cell_size).floor() as i32;
        let row = self.rows as i32 - 1 - (p.y / self.cell_size).floor() as i32;
        Cell::new(row, col)
    }

    /// Heading (radians from +x, counter-clockwise) of a move action; `None` for stay.
    pub fn heading_of(action: Action) -> Option<f32> {
        use std::f32::consts::{FRAC_PI_2, PI};
        match action {
            Action::Right => Some(0.0),
            Action::Up => Some(FRAC_PI_2),
            Action::Left => Some(PI),
            Action::Down => Some(-FRAC_PI_2),
            Action::Stay => None,
        }
    }
}

/// How robots move between cell centres within a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum RobotModel {
    /// Translates in any direction, never turns.
    #[default]
    Holonomic,
    /// Turns in place towards the next cell, then drives straight.
    DifferentialDrive,
}

/// Continuous motion settings.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct MotionConfig {
    /// Robot model.
    pub model: RobotModel,
    /// Peak linear speed of a drive phase, metres per second.
    pub max_speed: f32,
    /// Peak yaw rate of a turn phase, radians per second.
    pub max_yaw_rate: f32,
    /// Length of one tick, seconds.
    pub tick_seconds: f64,
}

/// Continuous collision checking of robot bodies.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct PhysicsConfig {
    /// Whether the check runs.
    pub enabled: bool,
    /// Sub-steps per tick.
    pub substeps: u32,
}

/// The scene seed, root of every random stream.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct SeedConfig(pub u64);

/// Data-parallelism inside systems. Systems split work into chunks whose results do not
/// depend on which thread computes them, so results are identical for any thread count.
#[derive(Resource, Clone)]
pub struct Parallelism {
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

impl std::fmt::Debug for Parallelism {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Parallelism({} threads)", self.threads())
    }
}

impl Parallelism {
    /// Everything on the calling thread.
    pub fn serial() -> Self {
        Self { pool: None }
    }

    /// A pool of `threads` workers (1 means serial).
    pub fn with_threads(threads: usize) -> Self {
        if threads <= 1 {
            return Self::serial();
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("panofleet-worker-{i}"))
            .build()
            .expect("spawning worker threads");
        Self {
            pool: Some(std::sync::Arc::new(pool)),
        }
    }

    /// Number of threads work is spread over.
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, |p| p.current_num_threads())
    }

    /// Calls `f(chunk_index, chunk)` for each `chunk_len`-sized chunk of `data`, in parallel
    /// when a pool is present.
    pub fn for_each_chunk_mut<T: Send>(
        &self,
        data: &mut [T],
        chunk_len: usize,
        f: impl Fn(usize, &mut [T]) + Sync,
    ) {
        use rayon::prelude::*;
        let chunk_len = chunk_len.max(1);
        match &self.pool {
            Some(pool) if data.len() > chunk_len => pool.install(|| {
                data.par_chunks_mut(chunk_len)
                    .enumerate()
                    .for_each(|(i, c)| f(i, c))
            }),
            _ => data
                .chunks_mut(chunk_len)
                .enumerate()
                .for_each(|(i, c)| f(i, c)),
        }
    }

    /// Like [`Parallelism::for_each_chunk_mut`] over two buffers chunked in step: calls
    /// `f(i, a_chunk, b_chunk)` with the i-th chunks of `a` (length `a_len`) and `b`
    /// (length `b_len`).
    pub fn for_each_chunk_pair_mut<A: Send, B: Send>(
        &self,
        a: &mut [A],
        a_len: usize,
        b: &mut [B],
        b_len: usize,
        f: impl Fn(usize, &mut [A], &mut [B]) + Sync,
    ) {
        use rayon::prelude::*;
        let (a_len, b_len) = (a_len.max(1), b_len.max(1));
        match &self.pool {
            Some(pool) if a.len() > a_len => pool.install(|| {
                a.par_chunks_mut(a_len)
                    .zip(b.par_chunks_mut(b_len))
                    .enumerate()
                    .for_each(|(i, (x, y))| f(i, x, y))
            }),
            _ => a
                .chunks_mut(a_len)
                .zip(b.chunks_mut(b_len))
                .enumerate()
                .for_each(|(i, (x, y))| f(i, x, y)),
        }
    }

    /// Runs `f` inside the pool (so nested rayon calls use it), or directly when serial.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(pool) => pool.install(f),
            None => f(),
        }
    }
}
