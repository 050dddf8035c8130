//! panofleet-explore: a fleet that explores a building together (the scene's
//! `mission: Explore(...)`). At the end of every tick, after the Map stage has fused what the
//! robots' cameras captured into the fleet's shared map, the explored grid is projected from
//! that map, the robots that reached their goal (or whose goal was explored meanwhile) get new
//! ones from the planner — Frontier, Viewpoints or Sweep — and every few ticks the surface
//! coverage is measured against the ground truth (for evaluation only: goals come from the map,
//! never from the ground truth). The MAPF policy drives the robots to their goals, which change
//! while they run (lifelong goals). See docs/fleet.md.
//!
//! | item | responsibility |
//! |---|---|
//! | [`ExplorePlugin`] | `mission: Explore(...)` → [`Exploration`] and `explore` (Record) |
//! | [`explored`] | the grid projected from the map, frontier clusters |
//! | [`planners`] | goal assignment: frontiers, viewpoints, sweep |
//! | [`coverage`] | the visible ground-truth surface and the map's coverage of it |

pub mod coverage;
pub mod explored;
pub mod picture;
pub mod planners;
pub mod spec;

use std::collections::{BTreeMap, BTreeSet};

use bevy_ecs::prelude::*;
use panofleet_capture::CaptureRig;
use panofleet_engine::camera::CameraId;
use panofleet_engine::distance::DistanceTables;
use panofleet_engine::prelude::*;
use panofleet_mapping::spec::{MapSharing, mapping_spec};
use panofleet_mapping::{FleetMaps, MapOwner};
use panofleet_reconstruction::TsdfVolume;
use serde::Serialize;
use spec::{ExplorePlanner, ExploreSpec, MissionSpec, mission_spec};

use coverage::{CoverageSettings, CoverageTarget};
use explored::{ExploredGrid, Frontier, Projection};
use planners::{
    Robot, START_UP_METRES, assign_frontiers, assign_viewpoints, start_up_goals, sweep_routes,
};

/// One measurement of an exploration in progress.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExploreSample {
    /// Ticks run.
    pub tick: u32,
    /// Share of the visible surface the map covers.
    pub coverage: f64,
    /// Metres the fleet has driven.
    pub metres: f64,
    /// Images fused so far.
    pub images: u64,
    /// Bytes of fused images (streamed frames) so far.
    pub image_bytes: u64,
    /// Bytes of changed map blocks (map updates) so far.
    pub update_bytes: u64,
    /// Frontier clusters now.
    pub frontiers: usize,
    /// Cells known free now.
    pub free_cells: usize,
}

/// An exploration's state.
#[derive(Resource)]
pub struct Exploration {
    /// The mission.
    pub spec: ExploreSpec,
    /// The grid projected from the fleet's map.
    pub explored: ExploredGrid,
    /// Frontier clusters of the last update.
    pub frontiers: Vec<Frontier>,
    /// The visible ground-truth surface (evaluation).
    pub target: CoverageTarget,
    /// Measurements, every `coverage_every` ticks and at the end.
    pub history: Vec<ExploreSample>,
    /// Goals handed out.
    pub goals_given: u64,
    /// Goals replaced before they were reached (the place was explored meanwhile).
    pub reassignments: u64,
    /// The tick at which the planner had nothing left to assign (the building is explored
    /// as far as the map tells).
    pub exhausted_at: Option<u32>,
    /// Wall time spent in the planner and the coverage measurements, seconds (not
    /// deterministic).
    pub seconds: f64,
    /// Sweep routes (Sweep planner), one per robot, and how far along each robot is.
    routes: Vec<Vec<Cell>>,
    route_next: Vec<usize>,
    /// Robots the last update had no goal for.
    idle: BTreeSet<u32>,
    camera_height: f32,
    /// Cells where a robot stood waiting for a goal (Viewpoints: never chosen again).
    visited: BTreeSet<Cell>,
    coverage_end: Option<f64>,
    last_update: Option<u32>,
}

impl Exploration {
    /// The last coverage measurement (0 before the first).
    pub fn coverage(&self) -> f64 {
        self.history.last().map_or(0.0, |s| s.coverage)
    }

    /// The first tick at which coverage reached `share`, if it has.
    pub fn time_to(&self, share: f64) -> Option<u32> {
        self.history
            .iter()
            .find(|s| s.coverage >= share)
            .map(|s| s.tick)
    }
}

/// How far a viewpoint's camera is taken to see (Viewpoints planner), metres.
pub const VIEW_RANGE: f32 = 6.0;

/// Turns the scene's `mission: Explore(...)` on (nothing without one).
///
/// | system | responsibility |
/// |---|---|
/// | `explore` | project the map, hand out goals, measure coverage (Record, after the trajectory log) |
#[derive(Default)]
pub struct ExplorePlugin;

impl Plugin for ExplorePlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let scene = sim.scene().clone();
        let Some(MissionSpec::Explore(spec)) = mission_spec(&scene)? else {
            return Ok(());
        };
        let mapping = mapping_spec(&scene)?;
        let refuse = |message: &str| SimError::Plugin {
            plugin: "ExplorePlugin".into(),
            message: message.into(),
        };
        if let Some(m) = &mapping
            && m.maps != MapSharing::Shared
            && spec.planner != ExplorePlanner::Sweep
        {
            return Err(scene
                .error(
                    "mapping.maps",
                    format!(
                        "the {} planner reads the fleet's one shared map",
                        spec.planner.name()
                    ),
                    "use `maps: Shared`, or planner: Sweep",
                )
                .into());
        }
        let voxel = mapping.as_ref().map_or(0.04, |m| m.voxel);
        let world_cfg = *sim.world().resource::<WorldConfig>();
        let grid = sim.world().resource::<OccupancyGrid>().map.clone();
        let starts = sim.instance().agents.starts.clone();
        let dock = starts
            .first()
            .copied()
            .ok_or_else(|| refuse("an exploration needs at least one robot"))?;
        // The cameras' height (the first camera on a robot), for viewpoints and coverage.
        let world = sim.world_mut();
        let camera_height = world
            .query::<(
                &CameraId,
                &MountPose,
                Option<&panofleet_engine::components::MountedOn>,
            )>()
            .iter(world)
            .filter(|(_, _, on)| on.is_some())
            .min_by_key(|(id, _, _)| id.0)
            .map_or(1.0, |(_, m, _)| m.offset.z);
        // The visible surface: seen from every other free cell reachable from the dock.
        let (component, _) = grid.components();
        let home = component[grid.index(dock)];
        let viewpoints: Vec<Cell> = grid
            .free_cells()
            .filter(|c| component[grid.index(*c)] == home && c.row % 2 == 0 && c.col % 2 == 0)
            .collect();
        let parallelism = world.resource::<Parallelism>().clone();
        // Without cameras (a sweep needs none) there is no surface to cover.
        let target = match world.get_resource_mut::<CaptureRig>() {
            Some(mut rig) => CoverageTarget::new(
                &mut rig,
                &world_cfg,
                &viewpoints,
                &CoverageSettings {
                    camera_height: camera_height as f64,
                    ..Default::default()
                },
                scene.seed,
                &parallelism,
            ),
            None => CoverageTarget {
                points: Vec::new(),
                visible_share: 0.0,
                distance: CoverageSettings::default().distance,
            },
        };
        let routes = if spec.planner == ExplorePlanner::Sweep {
            sweep_routes(&grid, dock, spec.sweep_spacing, starts.len())
        } else {
            Vec::new()
        };
        let coverage_end = match scene.end {
            EpisodeEnd::Coverage(c) => Some(c),
            _ => None,
        };
        sim.insert_resource(Exploration {
            spec: spec.clone(),
            explored: ExploredGrid::new(
                grid.height(),
                grid.width(),
                &world_cfg,
                voxel,
                Projection::default(),
            ),
            frontiers: Vec::new(),
            target,
            history: Vec::new(),
            goals_given: 0,
            reassignments: 0,
            exhausted_at: None,
            seconds: 0.0,
            route_next: vec![0; routes.len()],
            routes,
            idle: BTreeSet::new(),
            camera_height,
            visited: BTreeSet::new(),
            coverage_end,
            last_update: None,
        });
        sim.add_systems(
            SimSystems::Record,
            explore.after(panofleet_systems::metrics::record_trajectory),
        );
        Ok(())
    }

    fn name(&self) -> &str {
        "ExplorePlugin"
    }
}

/// The Viewpoints rule with the exploration's settings (the Viewpoints planner, and the
/// Frontier planner once no frontier is left for a robot).
fn viewpoint_goals(
    ex: &Exploration,
    map: &TsdfVolume,
    world: &WorldConfig,
    grid: &OccupancyGrid,
    robots: &[Robot],
    tables: &mut DistanceTables,
) -> Vec<(u32, Option<Cell>)> {
    assign_viewpoints(
        robots,
        &ex.explored,
        map,
        world,
        ex.camera_height,
        &ex.visited,
        VIEW_RANGE,
        ex.spec.viewpoint_stride,
        &grid.map,
        grid.version,
        tables,
    )
}

/// Record: projects the fleet's map onto the grid, gives new goals to the robots that need
/// them, and measures coverage on schedule (and sets the episode's target once reached).
#[allow(clippy::too_many_arguments)]
pub fn explore(
    mut exploration: ResMut<Exploration>,
    fleet: Option<Res<FleetMaps>>,
    grid: Res<OccupancyGrid>,
    world_cfg: Res<WorldConfig>,
    config: Res<EpisodeConfig>,
    mut state: ResMut<EpisodeState>,
    mut tables: ResMut<DistanceTables>,
    mut agents: Query<(&AgentId, &GridPos, &mut Goal, &EpisodeStats)>,
) {
    let started = std::time::Instant::now();
    let ex = &mut *exploration;
    let tick = state.tick;
    let map = fleet.as_ref().and_then(|f| f.map(MapOwner::Fleet));
    let due = ex
        .last_update
        .is_none_or(|t| tick >= t + ex.spec.update_every);
    let mut robots: Vec<Robot> = agents
        .iter()
        .map(|(id, pos, goal, _)| Robot {
            id: id.0,
            cell: pos.0,
            goal: goal.0,
            needs_goal: pos.0 == goal.0,
        })
        .collect();
    robots.sort_by_key(|r| r.id);
    // A robot that just reached its goal is served at once; one the planner had nothing for
    // waits for the next scheduled update.
    let anyone_waiting = robots
        .iter()
        .any(|r| r.needs_goal && !ex.idle.contains(&r.id));
    ex.visited
        .extend(robots.iter().filter(|r| r.needs_goal).map(|r| r.cell));
    if due || anyone_waiting {
        if let Some(m) = map {
            ex.explored.update(m);
        }
        ex.frontiers = ex.explored.frontiers(ex.spec.min_frontier);
        ex.last_update = Some(tick);
        // Before the map shows any free floor (depth from colour needs the robots to move
        // first) the map-reading planners have nothing to go on: the fleet fans out a metre.
        let starting = ex.spec.planner != ExplorePlanner::Sweep && ex.explored.counts().0 == 0;
        // A frontier goal whose frontier is gone is given up for a new one.
        if ex.spec.planner == ExplorePlanner::Frontier && !starting {
            for r in robots.iter_mut().filter(|r| !r.needs_goal) {
                let near =
                    |c: &Cell| (c.row - r.goal.row).abs() <= 1 && (c.col - r.goal.col).abs() <= 1;
                let still = ex.frontiers.iter().any(|f| f.cells.iter().any(near));
                if !still {
                    r.needs_goal = true;
                    ex.reassignments += 1;
                }
            }
        }
        let assigned: Vec<(u32, Option<Cell>)> = match ex.spec.planner {
            _ if starting => start_up_goals(
                &robots,
                &grid.map,
                grid.version,
                &mut tables,
                world_cfg.cell_size,
                START_UP_METRES,
            ),
            ExplorePlanner::Frontier => {
                let mut a = assign_frontiers(
                    &robots,
                    &ex.frontiers,
                    &ex.visited,
                    &grid.map,
                    grid.version,
                    &mut tables,
                );
                // No frontier left for a robot: what the map still lacks lies behind low
                // furniture or under the robots themselves, so the robot goes on to the
                // best viewpoint (the Viewpoints rule) until none sees anything new.
                if let Some(m) = map
                    && a.iter().any(|(_, g)| g.is_none())
                {
                    // Robots given a frontier keep it; those given none ask again.
                    let others: Vec<Robot> = robots
                        .iter()
                        .map(|r| match a.iter().find(|(id, _)| *id == r.id) {
                            Some((_, Some(g))) => Robot {
                                goal: *g,
                                needs_goal: false,
                                ..*r
                            },
                            _ => *r,
                        })
                        .collect();
                    for (id, g) in viewpoint_goals(ex, m, &world_cfg, &grid, &others, &mut tables) {
                        if let Some(slot) = a.iter_mut().find(|(i, _)| *i == id) {
                            slot.1 = g;
                        }
                    }
                }
                a
            }
            ExplorePlanner::Viewpoints => match map {
                Some(m) => viewpoint_goals(ex, m, &world_cfg, &grid, &robots, &mut tables),
                None => robots
                    .iter()
                    .filter(|r| r.needs_goal)
                    .map(|r| (r.id, None))
                    .collect(),
            },
            ExplorePlanner::Sweep => robots
                .iter()
                .filter(|r| r.needs_goal)
                .map(|r| {
                    let i = r.id as usize;
                    let route = &ex.routes[i];
                    // Skip waypoints already reached.
                    while ex.route_next[i] < route.len() && route[ex.route_next[i]] == r.cell {
                        ex.route_next[i] += 1;
                    }
                    let g = route.get(ex.route_next[i]).copied();
                    (r.id, g)
                })
                .collect(),
        };
        ex.idle = assigned
            .iter()
            .filter(|(_, g)| g.is_none())
            .map(|(id, _)| *id)
            .collect();
        let mut new_goal: BTreeMap<u32, Cell> = BTreeMap::new();
        let mut any_goal = false;
        for (id, g) in assigned {
            if let Some(g) = g {
                new_goal.insert(id, g);
                any_goal = true;
            }
        }
        // Goals stay distinct: a robot without a new goal holds its cell.
        for (id, pos, mut goal, _) in agents.iter_mut() {
            if let Some(g) = new_goal.get(&id.0) {
                if goal.0 != *g {
                    goal.0 = *g;
                    ex.goals_given += 1;
                }
            } else if robots.iter().any(|r| r.id == id.0 && r.needs_goal) && goal.0 != pos.0 {
                goal.0 = pos.0;
            }
        }
        if !any_goal && robots.iter().all(|r| r.needs_goal) && ex.exhausted_at.is_none() {
            ex.exhausted_at = Some(tick);
        }
    }
    let measure = tick.is_multiple_of(ex.spec.coverage_every) || tick + 1 >= config.max_steps;
    if measure {
        let coverage = map.map_or(0.0, |m| ex.target.coverage(m));
        let moves: u64 = agents.iter().map(|(_, _, _, s)| s.moves as u64).sum();
        let stats = fleet.as_ref().map(|f| f.stats.clone()).unwrap_or_default();
        let (free, _, _) = ex.explored.counts();
        ex.history.push(ExploreSample {
            tick,
            coverage,
            metres: moves as f64 * world_cfg.cell_size as f64,
            images: stats.images,
            image_bytes: stats.image_bytes,
            update_bytes: stats.update_bytes,
            frontiers: ex.frontiers.len(),
            free_cells: free,
        });
        if let Some(target) = ex.coverage_end
            && coverage >= target
        {
            state.target_reached = true;
        }
    }
    ex.seconds += started.elapsed().as_secs_f64();
}
