//! ASCII grid maps: `.` `G` `S` free; `@` `T` `O` `W` `#` blocked (MovingAI's letters plus `#`).

use super::{MapError, Origin};
use crate::grid::GridMap;

/// What a map character means.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellKind {
    /// Traversable.
    Free,
    /// Not traversable.
    Blocked,
}

impl CellKind {
    /// The meaning of `ch`, or `None` for a character maps do not use.
    pub fn of(ch: char) -> Option<CellKind> {
        match ch {
            '.' | 'G' | 'S' => Some(CellKind::Free),
            '@' | 'T' | 'O' | 'W' | '#' => Some(CellKind::Blocked),
            _ => None,
        }
    }
}

/// Parses map rows. `first_line` is the 1-based line of the first row in `origin`, and
/// `col_offset` the column where rows start there (for error positions).
pub fn parse_ascii_rows<S: AsRef<str>>(
    rows: &[S],
    origin: &Origin,
    first_line: usize,
    col_offset: usize,
) -> Result<GridMap, MapError> {
    if rows.is_empty() {
        return Err(MapError::syntax(
            origin,
            first_line,
            col_offset,
            "the map has no rows",
            "give at least one row of '.' (free) and '@' (blocked)",
        ));
    }
    let width = rows[0].as_ref().chars().count();
    if width == 0 {
        return Err(MapError::syntax(
            origin,
            first_line,
            col_offset,
            "the first map row is empty",
            "give rows of '.' (free) and '@' (blocked)",
        ));
    }
    let mut blocked = Vec::with_capacity(width * rows.len());
    for (r, row) in rows.iter().enumerate() {
        let row = row.as_ref();
        let n = row.chars().count();
        if n != width {
            return Err(MapError::syntax(
                origin,
                first_line + r,
                col_offset,
                format!("row {r} has {n} cells but row 0 has {width}"),
                "make every row the same width",
            ));
        }
        for (c, ch) in row.chars().enumerate() {
            match CellKind::of(ch) {
                Some(k) => blocked.push(k == CellKind::Blocked),
                None => {
                    return Err(MapError::syntax(
                        origin,
                        first_line + r,
                        col_offset + c,
                        format!("unknown map character {ch:?} at row {r}, column {c}"),
                        "use '.', 'G' or 'S' for free cells and '@', 'T', 'O', 'W' or '#' for blocked ones",
                    ));
                }
            }
        }
    }
    Ok(GridMap::from_blocked(rows.len() as u32, width as u32, blocked).expect("sizes checked"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Cell;

    #[test]
    fn parses_free_and_blocked() {
        let m = parse_ascii_rows(&["..@", "T.."], &Origin::Code, 1, 1).unwrap();
        assert_eq!((m.height(), m.width()), (2, 3));
        assert!(m.is_blocked(Cell::new(0, 2)));
        assert!(m.is_blocked(Cell::new(1, 0)));
        assert!(m.is_free(Cell::new(1, 1)));
    }

    #[test]
    fn ragged_rows_name_the_line() {
        let e = parse_ascii_rows(&["...", ".."], &Origin::Code, 10, 5)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":11:5:"), "{e}");
        assert!(e.contains("same width"), "{e}");
    }

    #[test]
    fn unknown_character_names_the_column() {
        let e = parse_ascii_rows(&["..x"], &Origin::Code, 1, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":1:3:"), "{e}");
    }
}
