//! Limits on every size, count and rate a scene or a command line can ask for, checked
//! before the work or the memory they would take is spent (docs/limits.md has the table).
//! The two limits that only guard memory can be raised for a machine that has it, through
//! the environment variables [`MAP_CELLS_VAR`] and [`DISTANCE_ENTRIES_VAR`]; the others guard
//! against values that are typos or that no run could finish.

/// Cells of one map (height × width): 2^24 = 16,777,216 (4096 × 4096). A map's derived
/// indexes and an agent's distance table take about 100 bytes a cell (a 12.8M-cell random
/// map with six agents: 1.1 GB; about 150 with physics).
pub const MAP_CELLS: u64 = 1 << 24;
/// Environment variable that raises [`MAP_CELLS`].
pub const MAP_CELLS_VAR: &str = "PANOFLEET_MAX_MAP_CELLS";
/// Agents × map cells: each agent keeps a distance table of 4 bytes per cell, so 2^28 entries
/// are 1 GiB.
pub const DISTANCE_ENTRIES: u64 = 1 << 28;
/// Environment variable that raises [`DISTANCE_ENTRIES`].
pub const DISTANCE_ENTRIES_VAR: &str = "PANOFLEET_MAX_DISTANCE_ENTRIES";
/// Agents of one scene.
pub const AGENTS: usize = 1 << 16;
/// Ticks of one episode (`max_steps`).
pub const MAX_STEPS: u32 = 1_000_000;
/// Length of one tick, seconds.
pub const TICK_SECONDS: f64 = 3600.0;
/// Physics sub-steps per tick.
pub const SUBSTEPS: u32 = 1024;
/// How far (metres) an obstacle in metres may reach beyond the map's edges.
pub const OBSTACLE_MARGIN_M: f64 = 10.0;
/// Capture rate of a camera, frames per second (`every: Hz(…)`).
pub const CAPTURE_HZ: f64 = 1000.0;
/// Frames one camera may capture in one episode.
pub const FRAMES_PER_CAMERA: u64 = 100_000;
/// Samples one IMU sensor may take in one episode (rate × episode length).
pub const IMU_SAMPLES: u64 = 100_000_000;
/// Threads of `--threads` and episodes at once of `--jobs`.
pub const THREADS: usize = 256;
/// Instances one sweep may select (`--instances`).
pub const INSTANCES: u64 = 10_000_000;
/// Episodes of one sweep (instances × agent counts × policies × FOVs).
pub const SWEEP_EPISODES: u64 = 10_000_000;
/// Side of a generated bench map (`--sizes`): 4096² cells is [`MAP_CELLS`].
pub const BENCH_MAP_SIDE: u64 = 4096;
/// Size of a scene, map, scenario or weights file read whole, bytes (1 GiB).
pub const INPUT_FILE_BYTES: u64 = 1 << 30;

fn from_env(var: &str, default: u64) -> u64 {
    std::env::var(var)
        .ok()
        .and_then(|v| v.trim().replace('_', "").parse().ok())
        .filter(|v| *v > 0)
        .unwrap_or(default)
}

/// The limit on map cells in force ([`MAP_CELLS`], or the value of [`MAP_CELLS_VAR`]).
pub fn map_cells() -> u64 {
    from_env(MAP_CELLS_VAR, MAP_CELLS)
}

/// The limit on agents × map cells in force ([`DISTANCE_ENTRIES`], or the value of
/// [`DISTANCE_ENTRIES_VAR`]).
pub fn distance_entries() -> u64 {
    from_env(DISTANCE_ENTRIES_VAR, DISTANCE_ENTRIES)
}

/// Why a map of `height × width` cells is refused, if it is: the message and the fix.
pub fn check_map_size(height: u32, width: u32) -> Result<(), (String, String)> {
    let cells = height as u64 * width as u64;
    let limit = map_cells();
    if cells > limit {
        return Err((
            format!("a {height}x{width} map has {cells} cells, more than the limit of {limit}"),
            format!(
                "use a smaller map; on a machine with the memory (about 100 bytes a cell, 150 with physics), raise the limit with {MAP_CELLS_VAR}={cells}"
            ),
        ));
    }
    Ok(())
}

/// Why `agents` agents on a map of `cells` cells are refused, if they are.
pub fn check_agents(agents: usize, cells: u64) -> Result<(), (String, String)> {
    if agents > AGENTS {
        return Err((
            format!("{agents} agents are more than the limit of {AGENTS}"),
            "use fewer agents".into(),
        ));
    }
    let entries = agents as u64 * cells;
    let limit = distance_entries();
    if entries > limit {
        return Err((
            format!(
                "{agents} agents on {cells} cells need {entries} distance-table entries ({} MiB), more than the limit of {limit}",
                (entries * 4) >> 20
            ),
            format!(
                "use fewer agents or a smaller map; on a machine with the memory, raise the limit with {DISTANCE_ENTRIES_VAR}={entries}"
            ),
        ));
    }
    Ok(())
}

/// Why `threads` threads are refused for `flag`, if they are.
pub fn check_threads(flag: &str, threads: usize) -> Result<(), String> {
    if threads == 0 || threads > THREADS {
        return Err(format!(
            "{flag} {threads}: use 1 to {THREADS} (this machine has {} cores; more threads than cores only add overhead)",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_checked_without_overflow() {
        assert!(check_map_size(4096, 4096).is_ok());
        let (m, fix) = check_map_size(65536, 65536).unwrap_err();
        assert!(
            m.contains("4294967296 cells") && fix.contains(MAP_CELLS_VAR),
            "{m} {fix}"
        );
        assert!(check_map_size(u32::MAX, u32::MAX).is_err());
        assert!(check_agents(16, 1600).is_ok());
        assert!(check_agents(1 << 20, 1).is_err());
        assert!(check_agents(100, 5000 * 5000).is_err());
        assert!(check_threads("--threads", 100_000).is_err());
        assert!(check_threads("--threads", 0).is_err());
        assert!(check_threads("--threads", 4).is_ok());
    }
}
