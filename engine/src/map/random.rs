//! The DCC-style random instance generator: each cell is blocked with probability `density`;
//! free cells are split into 4-connected components; each agent's start and goal are drawn
//! inside one component (chosen in proportion to its capacity ⌊size/2⌋) and all 2N cells are
//! distinct. Seeded; reproducible for a seed on every platform.

use rand::RngExt;

use super::{AgentPlacement, MapError};
use crate::grid::{Cell, GridMap};
use crate::rng::StreamRng;

/// A `height × width` map whose cells are blocked with probability `density`; a map over
/// the cell limit ([`crate::limits::check_map_size`]) is refused before anything is drawn.
pub fn generate_map(
    height: u32,
    width: u32,
    density: f64,
    rng: &mut StreamRng,
) -> Result<GridMap, MapError> {
    crate::limits::check_map_size(height, width)
        .map_err(|(message, fix)| MapError::TooLarge { message, fix })?;
    // Sizes in u64: `height * width` in u32 wraps for 65536 × 65536.
    let cells = height as u64 * width as u64;
    let blocked = (0..cells).map(|_| rng.random::<f64>() < density).collect();
    GridMap::from_blocked(height, width, blocked).ok_or_else(|| MapError::TooLarge {
        message: format!("a {height}x{width} map does not fit in memory"),
        fix: "use a smaller map".into(),
    })
}

/// Draws `agents` start/goal pairs as the DCC generator does; `None` when the map's components
/// cannot hold that many distinct pairs.
pub fn place_agents(map: &GridMap, agents: usize, rng: &mut StreamRng) -> Option<AgentPlacement> {
    let (ids, count) = map.components();
    let mut components: Vec<Vec<Cell>> = vec![Vec::new(); count as usize];
    for (i, id) in ids.iter().enumerate() {
        if *id != u32::MAX {
            components[*id as usize].push(map.cell(i));
        }
    }
    components.retain(|c| c.len() >= 2);
    let mut capacity: usize = components.iter().map(|c| c.len() / 2).sum();
    if capacity < agents {
        return None;
    }
    let mut out = AgentPlacement::default();
    for _ in 0..agents {
        let mut pick = rng.random_range(0..capacity as u64) as usize;
        let mut k = 0;
        while pick >= components[k].len() / 2 {
            pick -= components[k].len() / 2;
            k += 1;
        }
        let comp = &mut components[k];
        let s = comp.swap_remove(rng.random_range(0..comp.len() as u64) as usize);
        let g = comp.swap_remove(rng.random_range(0..comp.len() as u64) as usize);
        out.starts.push(s);
        out.goals.push(g);
        if comp.len() < 2 {
            components.remove(k);
        }
        capacity = components.iter().map(|c| c.len() / 2).sum();
    }
    Some(out)
}

/// A random map and agents; maps are redrawn (up to 1000 times) until the agents fit.
pub fn generate_instance(
    height: u32,
    width: u32,
    density: f64,
    agents: usize,
    rng: &mut StreamRng,
) -> Result<(GridMap, AgentPlacement), MapError> {
    const ATTEMPTS: u32 = 1000;
    for _ in 0..ATTEMPTS {
        let map = generate_map(height, width, density, rng)?;
        if let Some(p) = place_agents(&map, agents, rng) {
            return Ok((map, p));
        }
    }
    Err(MapError::Unplaceable {
        agents,
        height,
        width,
        density,
        attempts: ATTEMPTS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::distance::{DistanceTable, UNREACHABLE};
    use crate::rng::stream;
    use std::collections::HashSet;

    #[test]
    fn generated_pairs_are_distinct_and_connected() {
        let mut rng = stream(3, "test", 0);
        let (map, p) = generate_instance(20, 20, 0.3, 40, &mut rng).unwrap();
        let mut seen = HashSet::new();
        for (s, g) in p.starts.iter().zip(&p.goals) {
            assert!(map.is_free(*s) && map.is_free(*g));
            assert!(seen.insert(*s) && seen.insert(*g));
            assert_ne!(DistanceTable::compute(&map, *g).get(*s), UNREACHABLE);
        }
        let density = 1.0 - map.free_count() as f64 / map.len() as f64;
        assert!((0.15..0.45).contains(&density), "{density}");
    }

    #[test]
    fn same_seed_same_instance() {
        let a = generate_instance(10, 10, 0.3, 5, &mut stream(9, "test", 0)).unwrap();
        let b = generate_instance(10, 10, 0.3, 5, &mut stream(9, "test", 0)).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn a_map_whose_cell_count_overflows_u32_is_an_error_not_a_panic() {
        let e = generate_map(65536, 65536, 0.3, &mut stream(1, "test", 0)).unwrap_err();
        assert!(e.to_string().contains("4294967296 cells"), "{e}");
        let e = generate_instance(65536, 65536, 0.3, 4, &mut stream(1, "test", 0)).unwrap_err();
        assert!(e.to_string().contains("more than the limit"), "{e}");
    }

    #[test]
    fn too_many_agents_is_an_error() {
        let e = generate_instance(3, 3, 0.0, 5, &mut stream(1, "test", 0)).unwrap_err();
        assert!(e.to_string().contains("cannot place 5 agents"));
    }
}
