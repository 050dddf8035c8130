//! Components: the nouns of the world. Agents, obstacles, robot bodies, continuous poses and
//! the mount relation that attaches sensors (cameras, IMUs) to an agent.

use bevy_ecs::prelude::*;
use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::grid::{Action, Cell};

/// An agent's stable index: 0..n in scene order. Resources that hold per-agent arrays
/// (actions, rewards, observations) are indexed by it.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct AgentId(pub u32);

/// The grid cell an agent stands on.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridPos(pub Cell);

/// The grid cell an agent must reach.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Goal(pub Cell);

/// The action the agent took in the previous tick (`None` at episode start).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct LastAction(pub Option<Action>);

/// Per-episode statistics of one agent.
#[derive(Component, Clone, Copy, Debug, PartialEq, Default)]
pub struct EpisodeStats {
    /// Ticks in which the agent moved to another cell.
    pub moves: u32,
    /// Ticks in which the agent chose to stay.
    pub waits: u32,
    /// Moves reverted by the grid rules (out of map, obstacle, swap, vertex conflict).
    pub grid_collisions: u32,
    /// Contacts of the agent's body found by the continuous (physics) check.
    pub physical_collisions: u32,
    /// Tick after which the agent stood on its goal and has not left since (`None` when it is
    /// not on its goal now). Its sum-of-costs contribution.
    pub arrived_at: Option<u32>,
    /// Sum of rewards received this episode.
    pub reward: f32,
    /// Times the agent stepped onto its goal (with lifelong goals: the goals it reached).
    pub goals_reached: u32,
}

/// A robot's body: a disc of `radius` and `height`, both in metres.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct RobotBody {
    /// Disc radius, metres.
    pub radius: f32,
    /// Body height, metres.
    pub height: f32,
}

/// Continuous planar pose in the world frame (x east = +col, y north = −row, z up).
#[derive(Component, Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose {
    /// Position, metres.
    pub position: Vec2,
    /// Heading: angle of the body's forward axis from +x, counter-clockwise, radians.
    pub heading: f32,
}

/// Continuous planar velocity at the end of the last tick (or at the sampled time).
#[derive(Component, Clone, Copy, Debug, PartialEq, Default)]
pub struct Velocity {
    /// Linear velocity, metres per second, world frame.
    pub linear: Vec2,
    /// Yaw rate, radians per second.
    pub angular: f32,
}

/// Shape of an obstacle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ObstacleShape {
    /// One grid cell, blocked entirely.
    Cell(Cell),
    /// Axis-aligned box in the world frame, corners in metres.
    Box {
        /// Minimum corner (x, y), metres.
        min: Vec2,
        /// Maximum corner (x, y), metres.
        max: Vec2,
    },
    /// Vertical cylinder, centre and radius in metres.
    Circle {
        /// Centre (x, y), metres.
        center: Vec2,
        /// Radius, metres.
        radius: f32,
    },
}

/// Surface material of an obstacle, for rendering and semantic labels.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum Material {
    /// Painted plaster wall.
    #[default]
    Wall,
    /// Brick masonry.
    Brick,
    /// Wooden furniture.
    Wood,
    /// Bare concrete.
    Concrete,
    /// Brushed metal.
    Metal,
    /// Upholstery fabric.
    Fabric,
    /// An image texture loaded from a file (path relative to the scene file).
    Texture(String),
}

/// A static obstacle: shape, height above the floor (metres) and material.
///
/// Immutable: to move or change an obstacle, insert a new `Obstacle` (or despawn it). Hooks
/// then advance [`ObstacleEpoch`](crate::resources::ObstacleEpoch), which is how the grid,
/// the physics world and the renderer know to rebuild — without scanning every obstacle
/// every tick.
#[derive(Component, Clone, Debug, PartialEq)]
#[component(immutable, on_insert = obstacles_changed, on_remove = obstacles_changed)]
pub struct Obstacle {
    /// Where it stands: a grid cell, or a box or cylinder in metres.
    pub shape: ObstacleShape,
    /// Height above the floor, metres.
    pub height: f32,
    /// How its surfaces look and which label they get.
    pub material: Material,
}

fn obstacles_changed(
    mut world: bevy_ecs::world::DeferredWorld,
    _: bevy_ecs::lifecycle::HookContext,
) {
    if let Some(mut epoch) = world.get_resource_mut::<crate::resources::ObstacleEpoch>() {
        epoch.0 += 1;
    }
}

/// Attaches a sensor entity (camera, IMU) to the agent that carries it.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
#[relationship(relationship_target = Mounts)]
pub struct MountedOn(pub Entity);

/// The sensors mounted on an agent (kept in sync with [`MountedOn`]).
#[derive(Component, Debug, Default)]
#[relationship_target(relationship = MountedOn, linked_spawn)]
pub struct Mounts(Vec<Entity>);

impl Mounts {
    /// The mounted entities.
    pub fn entities(&self) -> &[Entity] {
        &self.0
    }
}

/// Where a mounted sensor sits on its carrier, in the carrier's body frame (x forward,
/// y left, z up), metres and radians.
#[derive(Component, Clone, Copy, Debug, PartialEq, Default)]
pub struct MountPose {
    /// Offset from the body origin on the floor, metres.
    pub offset: glam::Vec3,
    /// Yaw relative to the body heading, radians.
    pub yaw: f32,
}
