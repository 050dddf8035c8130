//! Grid geometry: cells (row, col), the five MAPF actions, and a static blocked/free map.
//!
//! Conventions (shared with the reference DCC environment): row 0 is the top line of the map,
//! actions are 0 up (row − 1), 1 down (row + 1), 2 left (col − 1), 3 right (col + 1), 4 stay.

use serde::{Deserialize, Serialize};

/// A grid cell, (row, col); row 0 is the top line of the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Row index, 0 at the top.
    pub row: i32,
    /// Column index, 0 at the left.
    pub col: i32,
}

impl Cell {
    /// The cell at `(row, col)`.
    pub const fn new(row: i32, col: i32) -> Self {
        Self { row, col }
    }

    /// The cell reached by taking `action` from here (no bounds check).
    pub fn step(self, action: Action) -> Self {
        let (dr, dc) = action.delta();
        Self::new(self.row + dr, self.col + dc)
    }

    /// Manhattan distance in cells.
    pub fn manhattan(self, other: Cell) -> u32 {
        self.row.abs_diff(other.row) + self.col.abs_diff(other.col)
    }

    /// The action that moves from `self` to the 4-neighbour `to`, or `Stay` when equal;
    /// `None` when `to` is neither.
    pub fn action_to(self, to: Cell) -> Option<Action> {
        match (to.row - self.row, to.col - self.col) {
            (-1, 0) => Some(Action::Up),
            (1, 0) => Some(Action::Down),
            (0, -1) => Some(Action::Left),
            (0, 1) => Some(Action::Right),
            (0, 0) => Some(Action::Stay),
            _ => None,
        }
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({}, {})", self.row, self.col)
    }
}

/// One of the five MAPF actions, numbered as the reference environment numbers them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[repr(u8)]
pub enum Action {
    /// row − 1
    Up = 0,
    /// row + 1
    Down = 1,
    /// col − 1
    Left = 2,
    /// col + 1
    Right = 3,
    /// stay in place
    #[default]
    Stay = 4,
}

impl Action {
    /// All actions in index order.
    pub const ALL: [Action; 5] = [
        Action::Up,
        Action::Down,
        Action::Left,
        Action::Right,
        Action::Stay,
    ];
    /// The four moves in index order.
    pub const MOVES: [Action; 4] = [Action::Up, Action::Down, Action::Left, Action::Right];

    /// (row, col) offset of the action.
    pub const fn delta(self) -> (i32, i32) {
        match self {
            Action::Up => (-1, 0),
            Action::Down => (1, 0),
            Action::Left => (0, -1),
            Action::Right => (0, 1),
            Action::Stay => (0, 0),
        }
    }

    /// The action with index `i` (0 up, 1 down, 2 left, 3 right, 4 stay).
    pub const fn from_index(i: usize) -> Option<Action> {
        match i {
            0 => Some(Action::Up),
            1 => Some(Action::Down),
            2 => Some(Action::Left),
            3 => Some(Action::Right),
            4 => Some(Action::Stay),
            _ => None,
        }
    }

    /// The index of the action (0 up … 4 stay).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The action that undoes this one.
    pub const fn reverse(self) -> Action {
        match self {
            Action::Up => Action::Down,
            Action::Down => Action::Up,
            Action::Left => Action::Right,
            Action::Right => Action::Left,
            Action::Stay => Action::Stay,
        }
    }
}

/// A static rectangular map of blocked and free cells (the output of every map source).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct GridMap {
    width: u32,
    height: u32,
    blocked: Vec<bool>,
}

impl GridMap {
    /// An all-free map of `height` rows and `width` columns.
    pub fn new(height: u32, width: u32) -> Self {
        Self {
            width,
            height,
            blocked: vec![false; width as usize * height as usize],
        }
    }

    /// A map from row-major blocked flags; `None` when the length is not `height × width`.
    pub fn from_blocked(height: u32, width: u32, blocked: Vec<bool>) -> Option<Self> {
        (blocked.len() == (width as usize) * (height as usize)).then_some(Self {
            width,
            height,
            blocked,
        })
    }

    /// Number of columns.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.blocked.len()
    }

    /// True for a 0 × 0 map.
    pub fn is_empty(&self) -> bool {
        self.blocked.is_empty()
    }

    /// Whether `cell` lies inside the map.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.row >= 0
            && cell.col >= 0
            && (cell.row as u32) < self.height
            && (cell.col as u32) < self.width
    }

    /// Row-major index of an in-bounds cell.
    pub fn index(&self, cell: Cell) -> usize {
        debug_assert!(self.contains(cell));
        cell.row as usize * self.width as usize + cell.col as usize
    }

    /// The cell of a row-major index.
    pub fn cell(&self, index: usize) -> Cell {
        Cell::new(
            (index / self.width as usize) as i32,
            (index % self.width as usize) as i32,
        )
    }

    /// Whether `cell` is inside the map and free.
    pub fn is_free(&self, cell: Cell) -> bool {
        self.contains(cell) && !self.blocked[self.index(cell)]
    }

    /// Whether `cell` is inside the map and blocked.
    pub fn is_blocked(&self, cell: Cell) -> bool {
        self.contains(cell) && self.blocked[self.index(cell)]
    }

    /// Marks a cell blocked or free (ignored outside the map).
    pub fn set_blocked(&mut self, cell: Cell, blocked: bool) {
        if self.contains(cell) {
            let i = self.index(cell);
            self.blocked[i] = blocked;
        }
    }

    /// Row-major blocked flags.
    pub fn blocked(&self) -> &[bool] {
        &self.blocked
    }

    /// Number of free cells.
    pub fn free_count(&self) -> usize {
        self.blocked.iter().filter(|b| !**b).count()
    }

    /// All free cells in row-major order.
    pub fn free_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        self.blocked
            .iter()
            .enumerate()
            .filter(|(_, b)| !**b)
            .map(|(i, _)| self.cell(i))
    }

    /// The free 4-neighbours of `cell`, in action order (up, down, left, right).
    pub fn free_neighbours(&self, cell: Cell) -> impl Iterator<Item = Cell> + '_ {
        Action::MOVES
            .into_iter()
            .map(move |a| cell.step(a))
            .filter(|c| self.is_free(*c))
    }

    /// The map as ASCII rows ('.' free, '@' blocked).
    pub fn to_ascii(&self) -> Vec<String> {
        (0..self.height)
            .map(|r| {
                (0..self.width)
                    .map(|c| {
                        if self.blocked[(r * self.width + c) as usize] {
                            '@'
                        } else {
                            '.'
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// 4-connected components of free cells: a component id per cell (`u32::MAX` for blocked),
    /// ids assigned in row-major order of each component's first cell.
    pub fn components(&self) -> (Vec<u32>, u32) {
        let mut id = vec![u32::MAX; self.len()];
        let mut next = 0u32;
        let mut stack = Vec::new();
        for start in 0..self.len() {
            if self.blocked[start] || id[start] != u32::MAX {
                continue;
            }
            id[start] = next;
            stack.push(start);
            while let Some(i) = stack.pop() {
                let c = self.cell(i);
                for n in self.free_neighbours(c) {
                    let j = self.index(n);
                    if id[j] == u32::MAX {
                        id[j] = next;
                        stack.push(j);
                    }
                }
            }
            next += 1;
        }
        (id, next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_round_trip_through_cells() {
        let c = Cell::new(3, 4);
        for a in Action::ALL {
            assert_eq!(c.action_to(c.step(a)), Some(a));
            assert_eq!(c.step(a).step(a.reverse()), c);
            assert_eq!(Action::from_index(a.index()), Some(a));
        }
        assert_eq!(c.action_to(Cell::new(5, 4)), None);
    }

    #[test]
    fn components_split_by_walls() {
        let mut m = GridMap::new(3, 3);
        for r in 0..3 {
            m.set_blocked(Cell::new(r, 1), true);
        }
        let (ids, n) = m.components();
        assert_eq!(n, 2);
        assert_eq!(ids[0], ids[3]);
        assert_ne!(ids[0], ids[2]);
        assert_eq!(ids[1], u32::MAX);
    }
}
