//! The field of view: the side l of an agent's square observation window, in cells (thesis
//! §2.4: 3×3 … 11×11). One rule, checked where a value is made: l is odd and at least 3, and
//! the window is smaller than the map it looks at ([`Fov::fits`]).

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Observation channels of a window: other agents, obstacles, and the four heuristic
/// channels (a move up, down, left, right lowers the distance to the goal).
pub const OBSERVATION_CHANNELS: usize = 6;

/// A checked window side l: odd, ≥ 3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Fov(u32);

/// Why a window side is not a field of view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FovError {
    /// Even, or below 3.
    #[error("the field of view must be an odd number of cells ≥ 3, found {0}")]
    NotOdd(u32),
    /// Not smaller than the map.
    #[error("the field of view ({fov}) must be smaller than the map ({height}x{width})")]
    LargerThanMap {
        /// The window side.
        fov: u32,
        /// Map rows.
        height: u32,
        /// Map columns.
        width: u32,
    },
}

impl FovError {
    /// How to fix it, in a user's words.
    pub fn fix(&self) -> &'static str {
        match self {
            FovError::NotOdd(_) => "use an odd side such as 3, 5, 7, 9 or 11",
            FovError::LargerThanMap { .. } => "use a smaller odd fov or a larger map",
        }
    }
}

impl Fov {
    /// The thesis's window, 9×9 (the reference DCC network).
    pub const DEFAULT: Fov = Fov(9);

    /// The window of side `side`, if it is odd and at least 3.
    pub fn new(side: u32) -> Result<Self, FovError> {
        if side < 3 || side.is_multiple_of(2) {
            return Err(FovError::NotOdd(side));
        }
        Ok(Fov(side))
    }

    /// The side l, cells.
    pub fn side(self) -> u32 {
        self.0
    }

    /// The radius (l − 1) / 2, cells.
    pub fn radius(self) -> i32 {
        (self.0 as i32 - 1) / 2
    }

    /// Cells in the window, l².
    pub fn cells(self) -> usize {
        (self.0 * self.0) as usize
    }

    /// Values of one observation, 6·l².
    pub fn observation_len(self) -> usize {
        OBSERVATION_CHANNELS * self.cells()
    }

    /// This window, if it is smaller than a `height` × `width` map.
    pub fn fits(self, height: u32, width: u32) -> Result<Self, FovError> {
        if self.0 >= height.min(width) {
            return Err(FovError::LargerThanMap {
                fov: self.0,
                height,
                width,
            });
        }
        Ok(self)
    }
}

impl Default for Fov {
    fn default() -> Self {
        Fov::DEFAULT
    }
}

impl std::fmt::Display for Fov {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl Serialize for Fov {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u32(self.0)
    }
}

impl<'de> Deserialize<'de> for Fov {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let side = u32::deserialize(d)?;
        Fov::new(side).map_err(|e| {
            serde::de::Error::custom(crate::scene::field_error(format!("`fov`: {e}"), e.fix()))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_odd_sides_from_three_are_windows() {
        for l in [3, 5, 7, 9, 11, 13] {
            assert_eq!(Fov::new(l).unwrap().side(), l);
        }
        for l in [0, 1, 2, 4, 10] {
            assert_eq!(Fov::new(l), Err(FovError::NotOdd(l)));
        }
        let f = Fov::new(9).unwrap();
        assert_eq!((f.radius(), f.cells(), f.observation_len()), (4, 81, 486));
    }

    #[test]
    fn a_window_must_be_smaller_than_the_map() {
        let f = Fov::new(5).unwrap();
        assert!(f.fits(6, 40).is_ok());
        assert_eq!(
            f.fits(5, 40),
            Err(FovError::LargerThanMap {
                fov: 5,
                height: 5,
                width: 40
            })
        );
    }

    #[test]
    fn scene_values_are_checked_when_read() {
        assert_eq!(ron::from_str::<Fov>("7").unwrap(), Fov::new(7).unwrap());
        let e = ron::from_str::<Fov>("4").unwrap_err().code.to_string();
        assert!(e.contains("odd") && e.contains("found 4"), "{e}");
    }
}
