//! The `Sim`: a built world and its tick schedule, with a small API for deterministic
//! headless tests (run N ticks or to the end, query agents and metrics, hash the world), the
//! agent bundle it spawns, and the obstacles and floor plan a scene starts with.

use bevy_ecs::prelude::*;

use crate::components::*;
use crate::grid::{Action, Cell};
use crate::motion::MotionSegment;
use crate::resources::*;

/// Everything an agent entity starts with.
#[derive(Bundle)]
pub struct AgentBundle {
    /// Index in scene order (per-agent arrays are indexed by it).
    pub id: AgentId,
    /// The start cell.
    pub pos: GridPos,
    /// The cell to reach.
    pub goal: Goal,
    /// `None`: the agent has not acted yet.
    pub last_action: LastAction,
    /// All zero, except `arrived_at` = 0 for an agent that starts on its goal.
    pub stats: EpisodeStats,
    /// The scene's robot disc.
    pub body: RobotBody,
    /// At the start cell's centre, heading +x.
    pub pose: Pose,
    /// Zero: the robot is at rest.
    pub velocity: Velocity,
    /// A segment that stays at the start pose (no motion yet).
    pub motion: MotionSegment,
}

/// One agent's state, as the test kit reports it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentSnapshot {
    /// Stable index.
    pub id: u32,
    /// Current cell.
    pub position: Cell,
    /// Goal cell.
    pub goal: Cell,
    /// Last action.
    pub last_action: Option<Action>,
    /// Episode statistics.
    pub stats: EpisodeStats,
    /// Continuous pose.
    pub pose: Pose,
}

/// A built world and its tick schedule.
pub struct Sim {
    pub(crate) world: World,
    pub(crate) schedule: Schedule,
    pub(crate) policy: &'static str,
    /// The Sync stage's index updates for [`Sim::refresh_indexes`], built on first use.
    pub(crate) indexes: Option<Schedule>,
}

impl Sim {
    /// Runs one tick; returns false (and does nothing) once the episode has ended.
    pub fn tick(&mut self) -> bool {
        if self.episode().done {
            return false;
        }
        self.schedule.run(&mut self.world);
        let mut clock = self.world.resource_mut::<SimClock>();
        clock.time_ns += clock.tick_ns;
        true
    }

    /// Brings the derived indexes (`AgentIndex`, `GoalDistances`, `OccupancyGrid`) up to the
    /// world between ticks, as the next tick's Sync stage would: for readers that look at the
    /// state a tick left (an environment handing out observations, a tool that changed a goal
    /// or an obstacle). The next tick's Sync finds nothing left to do but its cheap checks.
    pub fn refresh_indexes(&mut self) {
        self.indexes
            .get_or_insert_with(crate::sync::index_schedule)
            .run(&mut self.world);
    }

    /// Runs up to `n` ticks; returns how many ran.
    pub fn run(&mut self, n: u32) -> u32 {
        (0..n).take_while(|_| self.tick()).count() as u32
    }

    /// Runs until the episode ends; returns the ticks run.
    pub fn run_to_end(&mut self) -> u32 {
        let mut n = 0;
        while self.tick() {
            n += 1;
        }
        n
    }

    /// The episode's state.
    pub fn episode(&self) -> EpisodeState {
        *self.world.resource::<EpisodeState>()
    }

    /// The scene name of the running policy (e.g. `Greedy`).
    pub fn policy_name(&self) -> &'static str {
        self.policy
    }

    /// A resource.
    pub fn resource<R: Resource>(&self) -> &R {
        self.world.resource::<R>()
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world, mutably (e.g. to move an obstacle between ticks).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// All agents, ordered by id.
    pub fn agents(&mut self) -> Vec<AgentSnapshot> {
        let mut q = self
            .world
            .query::<(&AgentId, &GridPos, &Goal, &LastAction, &EpisodeStats, &Pose)>();
        let mut out: Vec<AgentSnapshot> = q
            .iter(&self.world)
            .map(|(id, p, g, a, s, pose)| AgentSnapshot {
                id: id.0,
                position: p.0,
                goal: g.0,
                last_action: a.0,
                stats: *s,
                pose: *pose,
            })
            .collect();
        out.sort_by_key(|a| a.id);
        out
    }

    /// A 64-bit FNV-1a hash of the simulation state: tick, time, and every agent's cell,
    /// goal, last action, statistics and continuous pose, in id order. Equal hashes after
    /// equal ticks mean bit-identical runs.
    pub fn world_hash(&mut self) -> u64 {
        let mut h = Fnv::default();
        let ep = self.episode();
        h.u64(ep.tick as u64);
        h.u64(ep.done as u64 | (ep.solved as u64) << 1);
        h.u64(self.resource::<SimClock>().time_ns);
        for a in self.agents() {
            h.u64(a.id as u64);
            h.i32(a.position.row);
            h.i32(a.position.col);
            h.i32(a.goal.row);
            h.i32(a.goal.col);
            h.u64(a.last_action.map_or(255, |x| x as u64));
            h.u64(a.stats.moves as u64);
            h.u64(a.stats.waits as u64);
            h.u64(a.stats.grid_collisions as u64);
            h.u64(a.stats.physical_collisions as u64);
            h.u64(a.stats.arrived_at.map_or(u64::MAX, |t| t as u64));
            h.u64(a.stats.reward.to_bits() as u64);
            h.u64(a.pose.position.x.to_bits() as u64);
            h.u64(a.pose.position.y.to_bits() as u64);
            h.u64(a.pose.heading.to_bits() as u64);
        }
        h.0
    }
}

#[derive(Clone, Copy)]
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
    fn i32(&mut self, v: i32) {
        self.u64(v as u32 as u64);
    }
}
