//! Who goes where next. Three planners assign goals to the robots that need one:
//!
//! - **Frontier** (Yamauchi 1997, with Burgard et al. 2005's coordination): frontier clusters of
//!   the explored grid, each robot to the cheapest cluster by path length, clusters another
//!   robot already heads for left to it while others remain, and a penalty for targets near
//!   other robots' goals that keeps the fleet apart.
//! - **Viewpoints**: known-free cells on a lattice and the frontier cells, each scored by what
//!   its 360° camera would see that the map lacks (rays cast into the map: unknown cells and
//!   surfaces never observed), assigned greedily by gain over path cost.
//! - **Sweep**: a boustrophedon over the floor plan's free cells reachable from the dock, cut
//!   into one contiguous stretch per robot (needs no map).
//!
//! Path costs come from the goal-distance tables (4-connected, the planner's grid). Goals are
//! kept distinct (LaCAM needs that): a taken cell moves the goal to the nearest free one.

use std::collections::{BTreeMap, BTreeSet};

use glam::Vec3;
use panofleet_engine::distance::{DistanceTables, UNREACHABLE};
use panofleet_engine::prelude::*;
use panofleet_reconstruction::TsdfVolume;

use crate::explored::{CellKnowledge, ExploredGrid, Frontier};

/// Cells within this distance of another robot's goal are penalised (Frontier), cells.
pub const SEPARATION: i32 = 6;
/// Path cells one cell of separation is worth.
const SEPARATION_WEIGHT: f64 = 2.0;

/// A robot's situation when goals are handed out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Robot {
    /// Agent id.
    pub id: u32,
    /// Where it stands.
    pub cell: Cell,
    /// Its goal now.
    pub goal: Cell,
    /// Whether it needs a new goal.
    pub needs_goal: bool,
}

/// A new goal near `target`: the nearest free cell no goal in `goals` holds, added to them.
fn claim(map: &GridMap, target: Cell, goals: &mut Vec<Cell>) -> Option<Cell> {
    let taken: BTreeSet<Cell> = goals.iter().copied().collect();
    let g = nearest_untaken(map, target, &taken)?;
    goals.push(g);
    Some(g)
}

/// The nearest free cell of `map` to `target` (breadth-first) that is not in `taken`.
pub fn nearest_untaken(map: &GridMap, target: Cell, taken: &BTreeSet<Cell>) -> Option<Cell> {
    if !map.contains(target) {
        return None;
    }
    let mut seen = vec![false; map.len()];
    let mut queue = std::collections::VecDeque::from([target]);
    seen[map.index(target)] = true;
    while let Some(c) = queue.pop_front() {
        if !map.is_blocked(c) && !taken.contains(&c) {
            return Some(c);
        }
        for a in [Action::Up, Action::Down, Action::Left, Action::Right] {
            let n = c.step(a);
            if map.contains(n) && !seen[map.index(n)] {
                seen[map.index(n)] = true;
                queue.push_back(n);
            }
        }
    }
    None
}

/// Where a robot standing on `at` is sent for frontier `f`: the cluster's cell nearest its
/// centre that is free in `map`, not `at` (its own body hides the floor there, so a frontier
/// can sit under it) and not `visited` (a frontier that stays after a robot stood on it cannot
/// be seen from there); `None` when no such cell is left.
fn frontier_target(
    f: &Frontier,
    at: Cell,
    visited: &BTreeSet<Cell>,
    map: &GridMap,
) -> Option<Cell> {
    let d2 = |c: &Cell| (c.row - f.target.row).pow(2) + (c.col - f.target.col).pow(2);
    f.cells
        .iter()
        .filter(|c| **c != at && !visited.contains(*c) && !map.is_blocked(**c))
        .min_by_key(|c| (d2(c), c.row, c.col))
        .copied()
}

fn chebyshev(a: Cell, b: Cell) -> i32 {
    (a.row - b.row).abs().max((a.col - b.col).abs())
}

/// Frontier assignment: returns the new goal of each robot that needs one (in `robots`'
/// order), `None` when nothing is left to explore for it.
pub fn assign_frontiers(
    robots: &[Robot],
    frontiers: &[Frontier],
    visited: &BTreeSet<Cell>,
    map: &GridMap,
    grid_version: u64,
    tables: &mut DistanceTables,
) -> Vec<(u32, Option<Cell>)> {
    let mut goals: Vec<Cell> = robots
        .iter()
        .filter(|r| !r.needs_goal)
        .map(|r| r.goal)
        .collect();
    // Clusters already targeted by a robot that keeps its goal.
    let mut claimed: BTreeSet<usize> = frontiers
        .iter()
        .enumerate()
        .filter(|(_, f)| f.cells.iter().any(|c| goals.contains(c)))
        .map(|(i, _)| i)
        .collect();
    let mut out = Vec::new();
    for r in robots.iter().filter(|r| r.needs_goal) {
        let mut best: Option<(f64, usize, Cell)> = None;
        for pass in 0..2 {
            for (i, f) in frontiers.iter().enumerate() {
                if pass == 0 && claimed.contains(&i) {
                    continue;
                }
                let Some(target) = frontier_target(f, r.cell, visited, map) else {
                    continue;
                };
                let d = tables.get_or_compute(map, grid_version, target).get(r.cell);
                if d == UNREACHABLE {
                    continue;
                }
                let crowd: i32 = goals
                    .iter()
                    .map(|g| (SEPARATION - chebyshev(*g, target)).max(0))
                    .sum();
                let score = d as f64 + SEPARATION_WEIGHT * crowd as f64 - (f.size() as f64).ln();
                if best.is_none_or(|b| score < b.0) {
                    best = Some((score, i, target));
                }
            }
            if best.is_some() {
                break;
            }
        }
        let goal = best.and_then(|(_, i, target)| {
            claimed.insert(i);
            claim(map, target, &mut goals)
        });
        out.push((r.id, goal));
    }
    out
}

/// Rays of a viewpoint's 360° camera: azimuths × elevations (degrees).
const AZIMUTHS: usize = 48;
const ELEVATIONS: [f32; 7] = [-60.0, -35.0, -15.0, 0.0, 15.0, 35.0, 60.0];

/// What a 360° camera at `eye` would see that the map lacks: of its rays (over the map, up to
/// `range` metres), those that reach a cell the fleet has not seen, or a surface — the floor,
/// the ceiling, a wall or furniture of an occupied cell — whose voxel the map has never
/// observed. A ray stops at the first matter the map holds (a voxel observed inside matter)
/// and at the first surface it reaches. The information gain of next-best-view planners
/// (unknown space and unseen surface), read from the map only.
pub fn viewpoint_gain(
    explored: &ExploredGrid,
    volume: &TsdfVolume,
    world: &WorldConfig,
    eye: Vec3,
    range: f32,
) -> u32 {
    let v = volume.voxel_size();
    let observed = |p: Vec3| {
        volume
            .voxel((p / v).round().as_ivec3())
            .is_some_and(|x| x.weight > 0.0)
    };
    let mut gain = 0;
    for a in 0..AZIMUTHS {
        let az = std::f32::consts::TAU * a as f32 / AZIMUTHS as f32;
        'ray: for el in ELEVATIONS {
            let (se, ce) = el.to_radians().sin_cos();
            let dir = Vec3::new(az.cos() * ce, az.sin() * ce, se);
            let mut t = 0.3;
            while t < range {
                let mut p = eye + dir * t;
                let surface = if p.z <= 0.0 || p.z >= world.room_height {
                    // Floor or ceiling: the point where the ray meets it.
                    let h = if p.z <= 0.0 { 0.0 } else { world.room_height };
                    p = eye + dir * ((h - eye.z) / dir.z);
                    true
                } else {
                    false
                };
                let cell = world.cell_at(p.truncate());
                match explored.knowledge(cell) {
                    CellKnowledge::Unknown => {
                        gain += 1;
                        continue 'ray;
                    }
                    CellKnowledge::Occupied => {
                        gain += u32::from(!observed(p));
                        continue 'ray;
                    }
                    CellKnowledge::Free if surface => {
                        gain += u32::from(!observed(p));
                        continue 'ray;
                    }
                    CellKnowledge::Free => {}
                }
                if volume
                    .voxel((p / v).round().as_ivec3())
                    .is_some_and(|x| x.weight > 0.0 && x.tsdf < 0.0)
                {
                    continue 'ray;
                }
                t += 1.5 * v;
            }
        }
    }
    gain
}

/// Viewpoint assignment: candidates on every `stride`-th known-free cell and on every
/// frontier cell (however small its cluster), not yet `visited`, scored by
/// [`viewpoint_gain`] (camera at `camera_height`, within `range` metres) over path cost; a
/// robot's goal is the best candidate not within [`SEPARATION`] of another robot's goal
/// (`None` when no candidate sees anything new). A visited viewpoint is never chosen again:
/// what its camera could not see from there it will not see the next time.
#[allow(clippy::too_many_arguments)]
pub fn assign_viewpoints(
    robots: &[Robot],
    explored: &ExploredGrid,
    volume: &TsdfVolume,
    world: &WorldConfig,
    camera_height: f32,
    visited: &BTreeSet<Cell>,
    range: f32,
    stride: u32,
    map: &GridMap,
    grid_version: u64,
    tables: &mut DistanceTables,
) -> Vec<(u32, Option<Cell>)> {
    let mut goals: Vec<Cell> = robots
        .iter()
        .filter(|r| !r.needs_goal)
        .map(|r| r.goal)
        .collect();
    let s = stride.max(1) as i32;
    let lattice = (0..explored.height() as i32)
        .filter(|r| r % s == 0)
        .flat_map(|r| {
            (0..explored.width() as i32)
                .filter(move |c| c % s == 0)
                .map(move |c| Cell::new(r, c))
        });
    let mut cells: BTreeSet<Cell> = lattice.collect();
    cells.extend(explored.frontiers(1).into_iter().flat_map(|f| f.cells));
    let candidates: Vec<Cell> = cells
        .into_iter()
        .filter(|c| {
            explored.knowledge(*c) == CellKnowledge::Free
                && !map.is_blocked(*c)
                && !visited.contains(c)
        })
        .collect();
    // Gains are cast lazily, nearest candidates first, and the search stops once even the
    // largest possible gain could not beat the best score so far (branch and bound).
    let max_gain = (AZIMUTHS * ELEVATIONS.len()) as f64;
    let mut gains: BTreeMap<Cell, u32> = BTreeMap::new();
    let mut out = Vec::new();
    for r in robots.iter().filter(|r| r.needs_goal) {
        let from = tables.get_or_compute(map, grid_version, r.cell);
        let mut near: Vec<(u32, Cell)> = candidates
            .iter()
            .map(|c| (from.get(*c), *c))
            .filter(|(d, _)| *d != UNREACHABLE)
            .collect();
        near.sort_unstable();
        let mut best: Option<(f64, Cell)> = None;
        for (d, c) in near {
            let cost = 8.0 + d as f64;
            if best.is_some_and(|b| max_gain / cost <= b.0) {
                break;
            }
            if goals.iter().any(|g| chebyshev(*g, c) < SEPARATION) {
                continue;
            }
            let gain = *gains.entry(c).or_insert_with(|| {
                let p = world.cell_center(c);
                viewpoint_gain(explored, volume, world, p.extend(camera_height), range)
            });
            if gain == 0 {
                continue;
            }
            let score = gain as f64 / cost;
            if best.is_none_or(|b| score > b.0) {
                best = Some((score, c));
            }
        }
        let goal = best.and_then(|(_, c)| claim(map, c, &mut goals));
        out.push((r.id, goal));
    }
    out
}

/// A boustrophedon over the free cells of `map` reachable from `dock`: every `spacing`-th
/// row, left to right then right to left, cut into `robots` contiguous stretches of about
/// equal length (one per robot, in id order).
pub fn sweep_routes(map: &GridMap, dock: Cell, spacing: u32, robots: usize) -> Vec<Vec<Cell>> {
    let (component, _) = map.components();
    let home = component[map.index(dock)];
    let s = spacing.max(1) as i32;
    let mut order = Vec::new();
    let first = (dock.row % s + s) % s;
    for (k, r) in (first..map.height() as i32).step_by(s as usize).enumerate() {
        let mut row: Vec<Cell> = (0..map.width() as i32)
            .map(|c| Cell::new(r, c))
            .filter(|c| !map.is_blocked(*c) && component[map.index(*c)] == home)
            .collect();
        // Waypoints every `spacing` cells along the row (and its last cell).
        let mut picked: Vec<Cell> = row.iter().copied().step_by(s as usize).collect();
        if let (Some(l), Some(p)) = (row.last(), picked.last())
            && l != p
        {
            picked.push(*l);
        }
        if k % 2 == 1 {
            picked.reverse();
        }
        row.clear();
        order.extend(picked);
    }
    let n = robots.max(1);
    let per = order.len().div_ceil(n).max(1);
    (0..n)
        .map(|i| order.iter().skip(i * per).take(per).copied().collect())
        .collect()
}

/// How far a robot walks before the fleet's map shows it any free floor, metres: depth from
/// colour gives nothing until a camera has frames a baseline apart, so a fleet on stereo must
/// move before any planner that reads the map has something to read.
pub const START_UP_METRES: f32 = 1.0;

/// Start-up goals, for a fleet whose map shows no free floor yet: each robot that needs a goal
/// walks about `metres` by path in a direction of its own (its id times the golden angle, so
/// the fleet fans out) — to the reachable cell at that path distance whose direction from the
/// robot is nearest — kept distinct from the other goals.
pub fn start_up_goals(
    robots: &[Robot],
    map: &GridMap,
    grid_version: u64,
    tables: &mut DistanceTables,
    cell_size: f32,
    metres: f32,
) -> Vec<(u32, Option<Cell>)> {
    let steps = ((metres / cell_size).round() as u32).max(1);
    let mut goals: Vec<Cell> = robots
        .iter()
        .filter(|r| !r.needs_goal)
        .map(|r| r.goal)
        .collect();
    let mut out = Vec::new();
    for r in robots.iter().filter(|r| r.needs_goal) {
        let from = tables.get_or_compute(map, grid_version, r.cell);
        let angle = r.id as f32 * 2.399_963;
        let (dx, dy) = (angle.cos(), angle.sin());
        // The farthest reachable path distance up to `steps`, then the best-aligned cell at it.
        let mut best: Option<(u32, f32, Cell)> = None;
        for row in 0..map.height() as i32 {
            for col in 0..map.width() as i32 {
                let c = Cell { row, col };
                let d = from.get(c);
                if d == UNREACHABLE || d == 0 || d > steps {
                    continue;
                }
                let (x, y) = ((col - r.cell.col) as f32, (r.cell.row - row) as f32);
                let along = (x * dx + y * dy) / (x * x + y * y).sqrt();
                let better = best.is_none_or(|(bd, ba, _)| d > bd || (d == bd && along > ba));
                if better {
                    best = Some((d, along, c));
                }
            }
        }
        let goal = best.and_then(|(_, _, target)| claim(map, target, &mut goals));
        out.push((r.id, goal));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use panofleet_engine::map::Origin;
    use panofleet_engine::map::parse_ascii_rows;

    fn map(rows: &[&str]) -> GridMap {
        let rows: Vec<String> = rows.iter().map(|s| s.to_string()).collect();
        parse_ascii_rows(&rows, &Origin::Code, 1, 1).unwrap()
    }

    fn frontier(cells: &[(i32, i32)]) -> Frontier {
        let cells: Vec<Cell> = cells.iter().map(|&(r, c)| Cell::new(r, c)).collect();
        Frontier {
            target: cells[0],
            cells,
        }
    }

    #[test]
    fn a_robot_standing_on_a_frontier_target_is_sent_to_another_cell_of_it() {
        let m = map(&["..........", "..........", ".........."]);
        let ring = frontier(&[(0, 4), (1, 3), (1, 4), (1, 5), (2, 4)]);
        let at = ring.target;
        let lone = [Robot {
            id: 0,
            cell: at,
            goal: at,
            needs_goal: true,
        }];
        let mut tables = DistanceTables::default();
        let a = assign_frontiers(&lone, &[ring], &BTreeSet::new(), &m, 1, &mut tables);
        let goal = a[0].1.expect("a goal");
        assert_ne!(goal, at);
        assert!(
            (goal.row - at.row).abs() + (goal.col - at.col).abs() <= 2,
            "{goal:?}"
        );
        // A one-cell frontier under the robot gives it nothing.
        let under = frontier(&[(at.row, at.col)]);
        assert_eq!(
            assign_frontiers(&lone, &[under], &BTreeSet::new(), &m, 1, &mut tables),
            vec![(0, None)]
        );
    }

    #[test]
    fn robots_go_to_the_nearest_frontier_and_do_not_share_one_while_another_is_left() {
        let m = map(&["..........", "..........", ".........."]);
        let left = frontier(&[(1, 0)]);
        let right = frontier(&[(1, 9)]);
        let robots = [
            Robot {
                id: 0,
                cell: Cell::new(1, 2),
                goal: Cell::new(1, 2),
                needs_goal: true,
            },
            Robot {
                id: 1,
                cell: Cell::new(1, 3),
                goal: Cell::new(1, 3),
                needs_goal: true,
            },
        ];
        let mut tables = DistanceTables::default();
        let a = assign_frontiers(
            &robots,
            &[left.clone(), right.clone()],
            &BTreeSet::new(),
            &m,
            1,
            &mut tables,
        );
        assert_eq!(
            a,
            vec![(0, Some(Cell::new(1, 0))), (1, Some(Cell::new(1, 9)))]
        );
        // With one frontier for two robots, both go there, to distinct cells.
        let a = assign_frontiers(&robots, &[left], &BTreeSet::new(), &m, 1, &mut tables);
        assert_eq!(a[0].1, Some(Cell::new(1, 0)));
        let g1 = a[1].1.unwrap();
        assert_ne!(g1, Cell::new(1, 0));
        assert!(chebyshev(g1, Cell::new(1, 0)) <= 1);
        // Nothing to explore: no goal.
        assert_eq!(
            assign_frontiers(&robots[..1], &[], &BTreeSet::new(), &m, 1, &mut tables),
            vec![(0, None)]
        );
    }

    #[test]
    fn a_sweep_visits_every_spaced_row_in_a_snake_split_among_robots() {
        let m = map(&[".....", ".@@@.", ".....", ".....", "....."]);
        let routes = sweep_routes(&m, Cell::new(0, 0), 2, 2);
        let all: Vec<Cell> = routes.concat();
        assert_eq!(
            all,
            vec![
                Cell::new(0, 0),
                Cell::new(0, 2),
                Cell::new(0, 4),
                Cell::new(2, 4),
                Cell::new(2, 2),
                Cell::new(2, 0),
                Cell::new(4, 0),
                Cell::new(4, 2),
                Cell::new(4, 4),
            ]
        );
        assert_eq!((routes[0].len(), routes[1].len()), (5, 4));
    }

    #[test]
    fn a_fleet_with_an_empty_map_fans_out_a_walk_apart() {
        let m = map(&[
            "...............",
            "...............",
            "...............",
            "...............",
            "...............",
            "...............",
            "...............",
        ]);
        let dock = Cell::new(3, 7);
        let robots: Vec<Robot> = (0..4)
            .map(|id| Robot {
                id,
                cell: Cell::new(3, 5 + id as i32),
                goal: Cell::new(3, 5 + id as i32),
                needs_goal: true,
            })
            .collect();
        let mut tables = DistanceTables::default();
        // 0.5 m cells: a metre is two steps of path.
        let a = start_up_goals(&robots, &m, 1, &mut tables, 0.5, 1.0);
        let goals: Vec<Cell> = a.iter().map(|(_, g)| g.expect("a goal")).collect();
        let distinct: BTreeSet<Cell> = goals.iter().copied().collect();
        assert_eq!(distinct.len(), 4, "{goals:?}");
        for (r, g) in robots.iter().zip(&goals) {
            let d = (g.row - r.cell.row).abs() + (g.col - r.cell.col).abs();
            assert!((1..=3).contains(&d), "{r:?} → {g:?}");
        }
        // Not all one way: the directions differ by the golden angle.
        assert!(goals.iter().any(|g| g.row < dock.row) && goals.iter().any(|g| g.row > dock.row));
        // A robot that keeps its goal keeps it, and nobody is sent there.
        let mut kept = robots.clone();
        kept[0].needs_goal = false;
        kept[0].goal = goals[1];
        let b = start_up_goals(&kept, &m, 1, &mut tables, 0.5, 1.0);
        assert_eq!(b.len(), 3);
        assert!(b.iter().all(|(_, g)| *g != Some(goals[1])), "{b:?}");
    }
}
