//! The free cells of a grid map as the planners' graph: row-major cell indices (`u32`) and up
//! to four free neighbours per cell, in action order (up, down, left, right).

use panofleet_engine::prelude::{Cell, GridMap};

/// Marker of "no cell" / "no agent" in the planners' flat arrays.
pub const NONE: u32 = u32::MAX;

/// Adjacency of the free cells of a [`GridMap`] (4-connected), stored flat.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GridGraph {
    width: u32,
    height: u32,
    /// Free neighbours of each cell; the first `degree[v]` entries are valid.
    neighbours: Vec<[u32; 4]>,
    degree: Vec<u8>,
    free: Vec<bool>,
}

impl GridGraph {
    /// The graph of the free cells of `map`.
    pub fn new(map: &GridMap) -> Self {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let blocked = map.blocked();
        let mut neighbours = vec![[NONE; 4]; w * h];
        let mut degree = vec![0u8; w * h];
        for v in 0..w * h {
            if blocked[v] {
                continue;
            }
            let (r, c) = (v / w, v % w);
            let candidates = [
                (r > 0).then(|| v - w),
                (r + 1 < h).then(|| v + w),
                (c > 0).then(|| v - 1),
                (c + 1 < w).then(|| v + 1),
            ];
            for u in candidates.into_iter().flatten() {
                if !blocked[u] {
                    neighbours[v][degree[v] as usize] = u as u32;
                    degree[v] += 1;
                }
            }
        }
        Self {
            width: map.width(),
            height: map.height(),
            neighbours,
            degree,
            free: blocked.iter().map(|b| !b).collect(),
        }
    }

    /// Number of cells (free or not): the length of per-cell arrays.
    pub fn cells(&self) -> usize {
        self.degree.len()
    }

    /// The free neighbours of cell `v`, in action order.
    #[inline]
    pub fn neighbours(&self, v: u32) -> &[u32] {
        let v = v as usize;
        &self.neighbours[v][..self.degree[v] as usize]
    }

    /// Number of free neighbours of `v`.
    #[inline]
    pub fn degree(&self, v: u32) -> usize {
        self.degree[v as usize] as usize
    }

    /// Whether `v` is a free cell.
    #[inline]
    pub fn is_free(&self, v: u32) -> bool {
        self.free.get(v as usize).copied().unwrap_or(false)
    }

    /// The index of an in-bounds cell.
    #[inline]
    pub fn index(&self, cell: Cell) -> u32 {
        debug_assert!(
            cell.row >= 0
                && cell.col >= 0
                && (cell.row as u32) < self.height
                && (cell.col as u32) < self.width
        );
        cell.row as u32 * self.width + cell.col as u32
    }

    /// The cell of an index.
    #[inline]
    pub fn cell(&self, v: u32) -> Cell {
        Cell::new((v / self.width) as i32, (v % self.width) as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_skip_walls_and_edges() {
        let mut m = GridMap::new(2, 3);
        m.set_blocked(Cell::new(0, 1), true);
        let g = GridGraph::new(&m);
        assert_eq!(g.neighbours(g.index(Cell::new(0, 0))), &[3]);
        assert_eq!(g.neighbours(g.index(Cell::new(1, 1))), &[3, 5]);
        assert_eq!(g.degree(g.index(Cell::new(0, 1))), 0);
        assert!(!g.is_free(1));
        assert_eq!(g.cell(5), Cell::new(1, 2));
    }
}
