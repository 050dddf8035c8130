//! The DCC test-set layout: `<dir>/<S>x<S>-<N>a/<S>x<S>-<N>a-<k>.map` and `.scen`
//! (k zero-padded to three digits).

use std::path::{Path, PathBuf};

use super::{AgentPlacement, MapError, Origin, read_map, read_scen};
use crate::grid::GridMap;

/// Paths of instance `instance` with `agents` agents on `size × size` maps under `dir`.
pub fn testset_paths(dir: &Path, size: u32, agents: usize, instance: u32) -> (PathBuf, PathBuf) {
    let set = format!("{size}x{size}-{agents}a");
    let stem = format!("{set}-{instance:03}");
    let folder = dir.join(&set);
    (
        folder.join(format!("{stem}.map")),
        folder.join(format!("{stem}.scen")),
    )
}

/// One loaded test-set instance.
#[derive(Clone, Debug)]
pub struct TestSetInstance {
    /// The map.
    pub map: GridMap,
    /// Starts and goals of all agents in the file.
    pub agents: AgentPlacement,
    /// The `.scen` file's per-agent reference lengths (4-connected shortest paths).
    pub reference_lengths: Vec<f64>,
}

impl TestSetInstance {
    /// Loads instance `instance` of the `size`/`agents` set under `dir`.
    pub fn load(dir: &Path, size: u32, agents: usize, instance: u32) -> Result<Self, MapError> {
        let (map_path, scen_path) = testset_paths(dir, size, agents, instance);
        let map = read_map(&map_path)?;
        let entries = read_scen(&scen_path)?;
        let origin = Origin::File(scen_path.clone());
        if entries.len() < agents {
            return Err(MapError::syntax(
                &origin,
                1,
                1,
                format!("{} agents listed, {agents} expected", entries.len()),
                "use a complete test-set file",
            ));
        }
        let entries = &entries[..agents];
        Ok(Self {
            map,
            agents: AgentPlacement {
                starts: entries.iter().map(|e| e.start).collect(),
                goals: entries.iter().map(|e| e.goal).collect(),
            },
            reference_lengths: entries.iter().map(|e| e.reference_length).collect(),
        })
    }
}
