//! Sync stage: rebuilds the indexes derived from the entities — the occupancy grid from the
//! obstacles (only when they change), the agent index (every tick) and each agent's goal
//! distance table (only when its goal or the grid changes). [`install_sync`] inserts them,
//! filled, before any plugin builds. Also here: the obstacles a scene spawns and the floor
//! plan rasterised from them ([`scene_obstacles`], [`floor_plan`]).

use std::sync::Arc;
use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;
use glam::Vec2;

use crate::components::{AgentId, Goal, GridPos, Obstacle, ObstacleShape};
use crate::distance::{DistanceTable, DistanceTables};
use crate::grid::{Cell, GridMap};
use crate::resources::{AgentIndex, ObstacleEpoch, OccupancyGrid, WorldConfig};
use crate::scene::{Instance, ObstacleSpec, Scene};
use crate::schedule::SimSystems;

/// Each agent's distance table to its own goal, by agent id.
#[derive(Resource, Default, Debug, Clone)]
pub struct GoalDistances {
    /// Grid version the tables were computed for.
    pub grid_version: u64,
    /// Table of each agent.
    pub tables: Vec<Arc<DistanceTable>>,
    /// The goal each table was computed for (read instead of the tables, which lie all
    /// over memory with many agents).
    pub goals: Vec<Cell>,
}

/// Wall-clock time of the policy stages (Talk + Decide): the thesis's "network step time".
#[derive(Resource, Default, Debug, Clone, Copy)]
pub struct PolicyTiming {
    started: Option<Instant>,
    /// Time of the last tick's policy stages.
    pub last: Duration,
    /// Sum over the episode.
    pub total: Duration,
    /// Ticks timed.
    pub ticks: u32,
}

impl PolicyTiming {
    /// Mean policy time per tick.
    pub fn mean(&self) -> Duration {
        if self.ticks == 0 {
            Duration::ZERO
        } else {
            self.total / self.ticks
        }
    }
}

/// Inserts the derived indexes, filled from the world as built, and adds the Sync stage's
/// systems; the builder runs it before every plugin, so that each can read the indexes.
///
/// | system | responsibility |
/// |---|---|
/// | `message_update_system` | double-buffered messages (Sync) |
/// | `rebuild_occupancy_grid` | the grid from the obstacles, when they changed (Sync) |
/// | `rebuild_agent_index` | entities, cells and goals by id; cell → agent (Sync) |
/// | `update_goal_distances` | each agent's distance table to its goal (Sync) |
pub fn install_sync(world: &mut World, schedule: &mut Schedule, map: &GridMap) {
    let (rows, cols) = (map.height(), map.width());
    let config = *world.resource::<WorldConfig>();
    let obstacles: Vec<Obstacle> = world.query::<&Obstacle>().iter(world).cloned().collect();
    world.insert_resource(OccupancyGrid {
        map: rasterize(rows, cols, &config, obstacles.iter()),
        version: 1,
    });
    world.insert_resource(AgentIndex::default());
    world.insert_resource(DistanceTables::default());
    world.insert_resource(GoalDistances::default());
    sync_indexes(world);
    schedule.add_systems(
        (
            bevy_ecs::message::message_update_system,
            rebuild_occupancy_grid,
            rebuild_agent_index,
            update_goal_distances,
        )
            .chain()
            .in_set(SimSystems::Sync),
    );
}

/// The Sync stage's index updates as a schedule of their own, to run outside the tick.
pub(crate) fn index_schedule() -> Schedule {
    let mut sync_schedule = Schedule::default();
    sync_schedule.add_systems(
        (
            rebuild_occupancy_grid,
            rebuild_agent_index,
            update_goal_distances,
        )
            .chain(),
    );
    sync_schedule
}

/// Runs the Sync stage's index updates once on `world` (outside the tick).
pub(crate) fn sync_indexes(world: &mut World) {
    index_schedule().run(world);
}

/// Marks every cell an obstacle's footprint overlaps (open overlap: touching is not enough).
pub fn rasterize_obstacle(map: &mut GridMap, world: &WorldConfig, obstacle: &Obstacle) {
    let s = world.cell_size;
    // Clamped to the map: cells outside it are never marked, and a footprint far beyond the
    // map (or not finite) costs no work.
    let (rows, cols) = (map.height() as i64, map.width() as i64);
    let cells_overlapping = |min: Vec2, max: Vec2| {
        let clamp = |v: f32, hi: i64| (v as f64).clamp(-1.0, hi as f64) as i32;
        let c0 = clamp((min.x / s).floor(), cols);
        let c1 = clamp((max.x / s).ceil(), cols) - 1;
        let y_rows = world.rows as f32;
        let r0 = clamp(y_rows - (max.y / s).ceil(), rows);
        let r1 = clamp(y_rows - 1.0 - (min.y / s).floor(), rows);
        (
            r0.max(0),
            r1.min(rows as i32 - 1),
            c0.max(0),
            c1.min(cols as i32 - 1),
        )
    };
    match obstacle.shape {
        ObstacleShape::Cell(c) => map.set_blocked(c, true),
        ObstacleShape::Box { min, max } => {
            let (r0, r1, c0, c1) = cells_overlapping(min, max);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    map.set_blocked(Cell::new(r, c), true);
                }
            }
        }
        ObstacleShape::Circle { center, radius } => {
            let (r0, r1, c0, c1) =
                cells_overlapping(center - Vec2::splat(radius), center + Vec2::splat(radius));
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let cell = Cell::new(r, c);
                    let lo = Vec2::new(c as f32 * s, (world.rows as i32 - 1 - r) as f32 * s);
                    let nearest = center.clamp(lo, lo + Vec2::splat(s));
                    if nearest.distance_squared(center) < radius * radius {
                        map.set_blocked(cell, true);
                    }
                }
            }
        }
    }
}

/// Rasterises all obstacles into a `rows × cols` grid.
pub fn rasterize<'a>(
    rows: u32,
    cols: u32,
    world: &WorldConfig,
    obstacles: impl IntoIterator<Item = &'a Obstacle>,
) -> GridMap {
    let mut map = GridMap::new(rows, cols);
    for o in obstacles {
        rasterize_obstacle(&mut map, world, o);
    }
    map
}

/// Rebuilds [`OccupancyGrid`] when obstacles were added, changed or removed.
pub fn rebuild_occupancy_grid(
    obstacles: Query<&Obstacle>,
    epoch: Res<ObstacleEpoch>,
    mut seen: Local<Option<u64>>,
    world: Res<WorldConfig>,
    mut grid: ResMut<OccupancyGrid>,
) {
    if *seen == Some(epoch.0) {
        return;
    }
    *seen = Some(epoch.0);
    let map = rasterize(
        grid.map.height(),
        grid.map.width(),
        &world,
        obstacles.iter(),
    );
    if map != grid.map {
        grid.map = map;
        grid.version += 1;
    }
}

/// Rebuilds [`AgentIndex`] from the agent components.
pub fn rebuild_agent_index(
    agents: Query<(Entity, &AgentId, &GridPos, &Goal)>,
    grid: Res<OccupancyGrid>,
    mut index: ResMut<AgentIndex>,
) {
    let n = agents.iter().len();
    let index = &mut *index;
    if index.cell_agent.len() != grid.map.len() {
        index.cell_agent = vec![AgentIndex::NONE; grid.map.len()];
    } else {
        // Clear only the cells of the last rebuild (the map is large, the fleet is not).
        for p in &index.positions {
            if grid.map.contains(*p) {
                index.cell_agent[grid.map.index(*p)] = AgentIndex::NONE;
            }
        }
    }
    index.entities.resize(n, Entity::PLACEHOLDER);
    index.positions.resize(n, Cell::new(0, 0));
    index.goals.resize(n, Cell::new(0, 0));
    for (e, id, pos, goal) in &agents {
        let i = id.0 as usize;
        index.entities[i] = e;
        index.positions[i] = pos.0;
        index.goals[i] = goal.0;
        if grid.map.contains(pos.0) {
            index.cell_agent[grid.map.index(pos.0)] = id.0;
        }
    }
}

/// Keeps each agent's goal distance table current.
pub fn update_goal_distances(
    index: Res<AgentIndex>,
    grid: Res<OccupancyGrid>,
    mut cache: ResMut<DistanceTables>,
    mut goal: ResMut<GoalDistances>,
) {
    let stale_grid = goal.grid_version != grid.version;
    let n = index.len();
    let goal = &mut *goal;
    goal.tables.truncate(n);
    goal.goals.truncate(n);
    for i in 0..n {
        let want = index.goals[i];
        if stale_grid || i >= goal.tables.len() || goal.goals[i] != want {
            let t = cache.get_or_compute(&grid.map, grid.version, want);
            if i < goal.tables.len() {
                goal.tables[i] = t;
                goal.goals[i] = want;
            } else {
                goal.tables.push(t);
                goal.goals.push(want);
            }
        }
    }
    goal.grid_version = grid.version;
}

pub(crate) fn start_policy_clock(mut t: ResMut<PolicyTiming>) {
    t.started = Some(Instant::now());
}

pub(crate) fn stop_policy_clock(mut t: ResMut<PolicyTiming>) {
    if let Some(s) = t.started.take() {
        let d = s.elapsed();
        t.last = d;
        t.total += d;
        t.ticks += 1;
    }
}

/// The obstacles of a scene as the simulation spawns them: every blocked cell of the
/// instance's map as a wall, then the scene's obstacles in metres.
pub fn scene_obstacles(scene: &Scene, instance: &Instance) -> Vec<Obstacle> {
    let wall_height = scene.walls.height.unwrap_or(scene.room_height);
    let mut obstacles: Vec<Obstacle> = instance
        .map
        .blocked()
        .iter()
        .enumerate()
        .filter(|(_, b)| **b)
        .map(|(i, _)| Obstacle {
            shape: ObstacleShape::Cell(instance.map.cell(i)),
            height: wall_height,
            material: scene.walls.material.clone(),
        })
        .collect();
    obstacles.extend(scene.obstacles.iter().map(ObstacleSpec::obstacle));
    obstacles
}

/// The occupancy grid a simulation of `scene` starts with (the map's blocked cells and the
/// obstacles in metres rasterised), without building one.
pub fn floor_plan(scene: &Scene, instance: &Instance) -> GridMap {
    let world = WorldConfig {
        cell_size: scene.cell_size,
        rows: instance.map.height(),
        room_height: scene.room_height,
    };
    crate::sync::rasterize(
        instance.map.height(),
        instance.map.width(),
        &world,
        scene_obstacles(scene, instance).iter(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::{Material, ObstacleShape};

    fn obstacle(shape: ObstacleShape) -> Obstacle {
        Obstacle {
            shape,
            height: 1.0,
            material: Material::Wall,
        }
    }

    #[test]
    fn rasterising_a_box_far_beyond_the_map_costs_no_work() {
        let world = WorldConfig {
            cell_size: 1.0,
            rows: 4,
            room_height: 2.5,
        };
        // ±1e5 m: 4·10^10 cells of footprint, clamped to the 4×5 map.
        let huge = obstacle(ObstacleShape::Box {
            min: Vec2::splat(-1e5),
            max: Vec2::splat(1e5),
        });
        let map = rasterize(4, 5, &world, [&huge]);
        assert_eq!(map.free_count(), 0);
        let far = obstacle(ObstacleShape::Circle {
            center: Vec2::new(1e9, -1e9),
            radius: 1e8,
        });
        let beside = obstacle(ObstacleShape::Box {
            min: Vec2::new(-3.0, 0.2),
            max: Vec2::new(1.5, 0.8),
        });
        let map = rasterize(4, 5, &world, [&far, &beside]);
        // Only the box's part on the map: the bottom row, columns 0 and 1.
        assert_eq!(map.free_count(), 18);
        assert!(map.is_blocked(Cell::new(3, 0)) && map.is_blocked(Cell::new(3, 1)));
    }
}
