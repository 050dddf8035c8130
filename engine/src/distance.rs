//! Per-goal 4-connected shortest-path distance tables (breadth-first search from the goal),
//! and their cache, recomputed only when the map or a goal changes.

use std::collections::HashMap;
use std::sync::Arc;

use bevy_ecs::prelude::Resource;

use crate::grid::{Cell, GridMap};

/// Distance value of a cell that cannot reach the goal (or is blocked / outside).
pub const UNREACHABLE: u32 = u32::MAX;

/// Shortest 4-connected path length (in moves) from every cell to one goal.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DistanceTable {
    goal: Cell,
    width: u32,
    height: u32,
    distance: Vec<u32>,
    closer: Vec<u8>,
}

impl DistanceTable {
    /// Breadth-first search from `goal` over the free cells of `map`.
    pub fn compute(map: &GridMap, goal: Cell) -> Self {
        let mut distance = vec![UNREACHABLE; map.len()];
        if map.is_free(goal) {
            let w = map.width() as usize;
            let h = map.height() as usize;
            let blocked = map.blocked();
            let mut queue = Vec::with_capacity(map.len());
            let g = map.index(goal);
            distance[g] = 0;
            queue.push(g as u32);
            let mut head = 0;
            while head < queue.len() {
                let i = queue[head] as usize;
                head += 1;
                let d = distance[i] + 1;
                let (r, c) = (i / w, i % w);
                let mut visit = |j: usize| {
                    if !blocked[j] && distance[j] == UNREACHABLE {
                        distance[j] = d;
                        queue.push(j as u32);
                    }
                };
                if r > 0 {
                    visit(i - w);
                }
                if r + 1 < h {
                    visit(i + w);
                }
                if c > 0 {
                    visit(i - 1);
                }
                if c + 1 < w {
                    visit(i + 1);
                }
            }
        }
        let closer = closer_moves(map, &distance);
        Self {
            goal,
            width: map.width(),
            height: map.height(),
            distance,
            closer,
        }
    }

    /// Per cell, a bit mask of the moves that lower the distance to the goal: bit k is set
    /// when the move with action index k (0 up, 1 down, 2 left, 3 right) leads to a cell with
    /// a smaller distance (the DHC/DCC heuristic channels). 0 on blocked cells.
    pub fn closer_moves(&self) -> &[u8] {
        &self.closer
    }

    /// The goal this table measures distance to.
    pub fn goal(&self) -> Cell {
        self.goal
    }

    /// Distance from `cell` to the goal; [`UNREACHABLE`] outside the map, on blocked cells and
    /// in other components.
    #[inline]
    pub fn get(&self, cell: Cell) -> u32 {
        if cell.row < 0
            || cell.col < 0
            || cell.row as u32 >= self.height
            || cell.col as u32 >= self.width
        {
            return UNREACHABLE;
        }
        self.distance[cell.row as usize * self.width as usize + cell.col as usize]
    }

    /// Distance by row-major index (no bounds check beyond the slice's).
    #[inline]
    pub fn get_index(&self, index: usize) -> u32 {
        self.distance[index]
    }

    /// Row-major distances.
    pub fn as_slice(&self) -> &[u32] {
        &self.distance
    }
}

fn closer_moves(map: &GridMap, distance: &[u32]) -> Vec<u8> {
    let w = map.width() as usize;
    let h = map.height() as usize;
    let blocked = map.blocked();
    let mut out = vec![0u8; distance.len()];
    for r in 0..h {
        for c in 0..w {
            let i = r * w + c;
            if blocked[i] {
                continue;
            }
            let d = distance[i];
            let mut m = 0u8;
            if r > 0 && distance[i - w] < d {
                m |= 1;
            }
            if r + 1 < h && distance[i + w] < d {
                m |= 2;
            }
            if c > 0 && distance[i - 1] < d {
                m |= 4;
            }
            if c + 1 < w && distance[i + 1] < d {
                m |= 8;
            }
            out[i] = m;
        }
    }
    out
}

/// Cache of distance tables keyed by goal cell, valid for one version of the occupancy grid.
#[derive(Resource, Default, Debug)]
pub struct DistanceTables {
    grid_version: u64,
    tables: HashMap<Cell, Arc<DistanceTable>>,
    computed: u64,
}

impl DistanceTables {
    /// The table for `goal`, computed on first use for the current grid version.
    pub fn get_or_compute(
        &mut self,
        map: &GridMap,
        grid_version: u64,
        goal: Cell,
    ) -> Arc<DistanceTable> {
        if grid_version != self.grid_version {
            self.tables.clear();
            self.grid_version = grid_version;
        }
        if let Some(t) = self.tables.get(&goal) {
            return t.clone();
        }
        self.computed += 1;
        let t = Arc::new(DistanceTable::compute(map, goal));
        self.tables.insert(goal, t.clone());
        t
    }

    /// The cached table for `goal`, if it is valid for `grid_version`.
    pub fn get(&self, grid_version: u64, goal: Cell) -> Option<&Arc<DistanceTable>> {
        (grid_version == self.grid_version)
            .then(|| self.tables.get(&goal))
            .flatten()
    }

    /// How many tables have been computed since the cache was created (for tests of the cache).
    pub fn computed_count(&self) -> u64 {
        self.computed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_goes_around_walls() {
        let mut m = GridMap::new(3, 3);
        m.set_blocked(Cell::new(0, 1), true);
        m.set_blocked(Cell::new(1, 1), true);
        let t = DistanceTable::compute(&m, Cell::new(0, 0));
        assert_eq!(t.get(Cell::new(0, 0)), 0);
        assert_eq!(t.get(Cell::new(0, 2)), 6);
        assert_eq!(t.get(Cell::new(0, 1)), UNREACHABLE);
        assert_eq!(t.get(Cell::new(-1, 0)), UNREACHABLE);
    }

    #[test]
    fn cache_recomputes_only_on_new_grid_version() {
        let m = GridMap::new(4, 4);
        let mut c = DistanceTables::default();
        c.get_or_compute(&m, 1, Cell::new(0, 0));
        c.get_or_compute(&m, 1, Cell::new(0, 0));
        assert_eq!(c.computed_count(), 1);
        c.get_or_compute(&m, 2, Cell::new(0, 0));
        assert_eq!(c.computed_count(), 2);
    }
}
