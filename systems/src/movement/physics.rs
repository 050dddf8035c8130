//! The continuous collision check: each robot is a disc sensor collider moved along its
//! tick's motion segment in sub-steps; obstacles are fixed colliders (cell squares, boxes,
//! cylinders). Overlaps that rapier2d's narrow phase reports are physical collisions — plans
//! that are legal on the grid but unsafe for the robot's size.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use panofleet_engine::motion::MotionSegment;
use panofleet_engine::prelude::*;
use rapier2d::prelude::{ActiveCollisionTypes, ColliderBuilder, ColliderHandle};

const OBSTACLE_TAG: u128 = 1 << 64;

/// What a robot body touched.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ContactWith {
    /// Another robot, by agent id.
    Agent(u32),
    /// A static obstacle (its index in spawn order).
    Obstacle(u32),
}

/// A contact found during a tick (one per touching pair per tick).
#[derive(Message, Clone, Copy, Debug, PartialEq)]
pub struct PhysicalCollision {
    /// Tick (1-based) in which it happened.
    pub tick: u32,
    /// Agent id of the first body.
    pub agent: u32,
    /// The other body.
    pub other: ContactWith,
    /// Seconds after the tick's start of the first sub-step in contact.
    pub at_seconds: f64,
    /// Midpoint between the two bodies' centres (agent–agent) or the agent's centre, metres.
    pub position: glam::Vec2,
}

/// rapier2d state for the contact check.
#[derive(Resource)]
pub struct PhysicsWorld {
    rapier: rapier2d::pipeline::PhysicsWorld,
    agents: Vec<ColliderHandle>,
    obstacles: Vec<ColliderHandle>,
    built: bool,
}

impl PhysicsWorld {
    /// An empty world; colliders are created on the first checked tick.
    pub fn from_world(_world: &mut World) -> Self {
        Self {
            rapier: rapier2d::pipeline::PhysicsWorld::new(),
            agents: Vec::new(),
            obstacles: Vec::new(),
            built: false,
        }
    }

    fn rebuild_obstacles<'a>(
        &mut self,
        world_cfg: &WorldConfig,
        obstacles: impl Iterator<Item = &'a Obstacle>,
    ) {
        for h in self.obstacles.drain(..) {
            self.rapier.remove_collider(h);
        }
        let s = world_cfg.cell_size;
        for (k, o) in obstacles.enumerate() {
            let builder = match o.shape {
                ObstacleShape::Cell(c) => {
                    ColliderBuilder::cuboid(s / 2.0, s / 2.0).translation(world_cfg.cell_center(c))
                }
                ObstacleShape::Box { min, max } => {
                    ColliderBuilder::cuboid((max.x - min.x) / 2.0, (max.y - min.y) / 2.0)
                        .translation((min + max) / 2.0)
                }
                ObstacleShape::Circle { center, radius } => {
                    ColliderBuilder::ball(radius).translation(center)
                }
            };
            let h = self
                .rapier
                .colliders
                .insert(builder.user_data(OBSTACLE_TAG | k as u128));
            self.obstacles.push(h);
        }
    }

    fn ensure_agents(&mut self, bodies: &[(u32, f32, glam::Vec2)]) {
        if self.agents.len() == bodies.len() {
            return;
        }
        for h in self.agents.drain(..) {
            self.rapier.remove_collider(h);
        }
        for &(id, radius, p) in bodies {
            let h = self.rapier.colliders.insert(
                ColliderBuilder::ball(radius)
                    .sensor(true)
                    .active_collision_types(ActiveCollisionTypes::all())
                    .translation(p)
                    .user_data(id as u128),
            );
            self.agents.push(h);
        }
    }
}

fn decode(user_data: u128) -> ContactWith {
    if user_data & OBSTACLE_TAG != 0 {
        ContactWith::Obstacle((user_data & 0xFFFF_FFFF) as u32)
    } else {
        ContactWith::Agent(user_data as u32)
    }
}

/// Moves every robot body along its segment in `substeps` steps and reports each touching
/// pair once per tick (a [`PhysicalCollision`] message and the agents' statistics).
#[allow(clippy::too_many_arguments)]
pub fn check_physical_contacts(
    config: Res<PhysicsConfig>,
    motion: Res<MotionConfig>,
    world_cfg: Res<WorldConfig>,
    state: Res<EpisodeState>,
    mut physics: ResMut<PhysicsWorld>,
    obstacles: Query<&Obstacle>,
    changed_obstacles: Query<(), Changed<Obstacle>>,
    mut removed_obstacles: RemovedComponents<Obstacle>,
    mut agents: Query<(&AgentId, &RobotBody, &MotionSegment, &mut EpisodeStats)>,
    mut out: MessageWriter<PhysicalCollision>,
) {
    let obstacles_changed = !changed_obstacles.is_empty() || removed_obstacles.read().count() > 0;
    if !config.enabled {
        return;
    }
    let physics = &mut *physics;
    if !physics.built || obstacles_changed {
        physics.rebuild_obstacles(&world_cfg, obstacles.iter());
        physics.built = true;
    }
    let mut bodies: Vec<(u32, f32, glam::Vec2, MotionSegment)> = agents
        .iter()
        .map(|(id, body, seg, _)| (id.0, body.radius, seg.from, *seg))
        .collect();
    bodies.sort_by_key(|b| b.0);
    physics.ensure_agents(&bodies.iter().map(|b| (b.0, b.1, b.2)).collect::<Vec<_>>());

    let mut found: BTreeMap<(u32, ContactWith), (f64, glam::Vec2)> = BTreeMap::new();
    let substeps = config.substeps.max(1);
    for k in 1..=substeps {
        let t = motion.tick_seconds * k as f64 / substeps as f64;
        for (i, b) in bodies.iter().enumerate() {
            let p = b.3.sample(t).position.as_vec2();
            if let Some(c) = physics.rapier.colliders.get_mut(physics.agents[i]) {
                c.set_translation(p);
            }
        }
        physics.rapier.detect_collisions(&(), &());
        for (_, c1, _, c2, touching) in physics.rapier.intersection_pairs() {
            if !touching {
                continue;
            }
            let (a, b) = (decode(c1.user_data), decode(c2.user_data));
            let (agent, other, pos) = match (a, b) {
                (ContactWith::Agent(x), ContactWith::Agent(y)) => {
                    let mid = (c1.translation() + c2.translation()) / 2.0;
                    (x.min(y), ContactWith::Agent(x.max(y)), mid)
                }
                (ContactWith::Agent(x), o @ ContactWith::Obstacle(_)) => (x, o, c1.translation()),
                (o @ ContactWith::Obstacle(_), ContactWith::Agent(x)) => (x, o, c2.translation()),
                _ => continue,
            };
            found.entry((agent, other)).or_insert((t, pos));
        }
    }
    if found.is_empty() {
        return;
    }
    let mut per_agent: BTreeMap<u32, u32> = BTreeMap::new();
    for (&(agent, other), &(at_seconds, position)) in &found {
        *per_agent.entry(agent).or_default() += 1;
        if let ContactWith::Agent(o) = other {
            *per_agent.entry(o).or_default() += 1;
        }
        out.write(PhysicalCollision {
            tick: state.tick,
            agent,
            other,
            at_seconds,
            position,
        });
    }
    for (id, _, _, mut stats) in &mut agents {
        if let Some(n) = per_agent.get(&id.0) {
            stats.physical_collisions += n;
        }
    }
}
