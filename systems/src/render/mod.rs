//! Rendering: the top-down view of the grid (thesis Figure 2.1 style).

pub mod topdown;
