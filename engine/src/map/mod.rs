//! Map and instance sources: inline ASCII maps, MovingAI `.map` + `.scen` files, the DCC-style
//! random generator and the DCC test-set layout.

mod ascii;
mod movingai;
mod random;
mod testset;

use std::path::PathBuf;

pub use ascii::{CellKind, parse_ascii_rows};
pub use movingai::{ScenEntry, parse_map, parse_scen, read_map, read_scen};
pub use random::{generate_instance, generate_map, place_agents};
pub use testset::{TestSetInstance, testset_paths};

use crate::grid::Cell;

/// Where a map or instance came from, for error messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// A file on disk.
    File(PathBuf),
    /// Rows written inline in a scene file (the path of the scene file).
    Inline(PathBuf),
    /// Built in code.
    Code,
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Origin::File(p) => write!(f, "{}", p.display()),
            Origin::Inline(p) => write!(f, "{} (inline map)", p.display()),
            Origin::Code => write!(f, "<map built in code>"),
        }
    }
}

/// An error in a map or scenario source: it names the file, the line and column, what was
/// wrong and how to fix it.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error(
        "{path}: cannot read the file: {source}; check the path (relative paths are resolved from the scene file's folder)"
    )]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The content is malformed at a place.
    #[error("{origin}:{line}:{col}: {message}; {fix}")]
    Syntax {
        /// Which file.
        origin: Origin,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// What is wrong.
        message: String,
        /// How to fix it.
        fix: String,
    },
    /// A map over the size limits (engine/src/limits.rs).
    #[error("{message}; {fix}")]
    TooLarge {
        /// What is too large, and the limit.
        message: String,
        /// How to go on.
        fix: String,
    },
    /// The random generator could not place the agents.
    #[error(
        "cannot place {agents} agents with distinct starts and goals on a {height}x{width} map of density {density} after {attempts} maps; lower the density or the agent count"
    )]
    Unplaceable {
        /// Requested agents.
        agents: usize,
        /// Map rows.
        height: u32,
        /// Map columns.
        width: u32,
        /// Obstacle density.
        density: f64,
        /// Maps tried.
        attempts: u32,
    },
}

impl MapError {
    pub(crate) fn syntax(
        origin: &Origin,
        line: usize,
        col: usize,
        message: impl Into<String>,
        fix: impl Into<String>,
    ) -> Self {
        MapError::Syntax {
            origin: origin.clone(),
            line,
            col,
            message: message.into(),
            fix: fix.into(),
        }
    }
}

/// Start and goal cells of the agents of an instance, index i = agent i.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct AgentPlacement {
    /// Start cells.
    pub starts: Vec<Cell>,
    /// Goal cells.
    pub goals: Vec<Cell>,
}
