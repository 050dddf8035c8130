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
    /// A static obstacle (the contact's position says where).
    Obstacle,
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
    obstacle_epoch: Option<u64>,
}

impl PhysicsWorld {
    /// An empty world; colliders are created on the first checked tick.
    pub fn from_world(_world: &mut World) -> Self {
        Self {
            rapier: rapier2d::pipeline::PhysicsWorld::new(),
            agents: Vec::new(),
            obstacles: Vec::new(),
            built: false,
            obstacle_epoch: None,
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
        let mut cells = Vec::new();
        let mut builders = Vec::new();
        for o in obstacles {
            match o.shape {
                ObstacleShape::Cell(c) => cells.push(c),
                ObstacleShape::Box { min, max } => builders.push(
                    ColliderBuilder::cuboid((max.x - min.x) / 2.0, (max.y - min.y) / 2.0)
                        .translation((min + max) / 2.0),
                ),
                ObstacleShape::Circle { center, radius } => {
                    builders.push(ColliderBuilder::ball(radius).translation(center))
                }
            }
        }
        // Blocked map cells become a few large rectangles: far fewer leaves for rapier's BVH
        // to refit every sub-step, the same covered area.
        for (top, bottom, left, right) in merge_cells(cells) {
            let (w, h) = ((right - left + 1) as f32 * s, (bottom - top + 1) as f32 * s);
            let top_left =
                world_cfg.cell_center(Cell::new(top, left)) + glam::Vec2::new(-s, s) / 2.0;
            let centre = top_left + glam::Vec2::new(w, -h) / 2.0;
            builders.push(ColliderBuilder::cuboid(w / 2.0, h / 2.0).translation(centre));
        }
        for b in builders {
            let h = self.rapier.colliders.insert(b.user_data(OBSTACLE_TAG));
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

/// Covers a set of cells with rectangles (top row, bottom row, left col, right col): runs
/// along each row, then runs with the same columns in consecutive rows merged.
fn merge_cells(mut cells: Vec<Cell>) -> Vec<(i32, i32, i32, i32)> {
    cells.sort_unstable();
    cells.dedup();
    let mut runs: Vec<(i32, i32, i32)> = Vec::new(); // (row, left, right)
    for c in cells {
        match runs.last_mut() {
            Some(r) if r.0 == c.row && r.2 + 1 == c.col => r.2 = c.col,
            _ => runs.push((c.row, c.col, c.col)),
        }
    }
    let mut open: std::collections::HashMap<(i32, i32), usize> = std::collections::HashMap::new();
    let mut rects: Vec<(i32, i32, i32, i32)> = Vec::new();
    for (row, left, right) in runs {
        match open.get(&(left, right)).copied() {
            Some(k) if rects[k].1 + 1 == row => rects[k].1 = row,
            _ => {
                open.insert((left, right), rects.len());
                rects.push((row, row, left, right));
            }
        }
    }
    rects
}

fn decode(user_data: u128) -> ContactWith {
    if user_data & OBSTACLE_TAG != 0 {
        ContactWith::Obstacle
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
    obstacle_epoch: Res<ObstacleEpoch>,
    mut agents: Query<(&AgentId, &RobotBody, &MotionSegment, &mut EpisodeStats)>,
    mut out: MessageWriter<PhysicalCollision>,
) {
    if !config.enabled {
        return;
    }
    let obstacles_changed = physics.obstacle_epoch != Some(obstacle_epoch.0);
    let physics = &mut *physics;
    if !physics.built || obstacles_changed {
        physics.rebuild_obstacles(&world_cfg, obstacles.iter());
        physics.built = true;
        physics.obstacle_epoch = Some(obstacle_epoch.0);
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
                // Only moved bodies are marked modified, so rapier refits just those.
                if c.translation() != p {
                    c.set_translation(p);
                }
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
                (ContactWith::Agent(x), o @ ContactWith::Obstacle) => (x, o, c1.translation()),
                (o @ ContactWith::Obstacle, ContactWith::Agent(x)) => (x, o, c2.translation()),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_rectangles_cover_exactly_the_cells() {
        let cells: Vec<Cell> = [(0, 0), (0, 1), (1, 0), (1, 1), (1, 3), (2, 3), (3, 0)]
            .iter()
            .map(|&(r, c)| Cell::new(r, c))
            .collect();
        let rects = merge_cells(cells.clone());
        assert_eq!(rects, vec![(0, 1, 0, 1), (1, 2, 3, 3), (3, 3, 0, 0)]);
        let covered: usize = rects
            .iter()
            .map(|r| ((r.1 - r.0 + 1) * (r.3 - r.2 + 1)) as usize)
            .sum();
        assert_eq!(covered, cells.len());
    }
}
