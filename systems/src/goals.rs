//! Lifelong goals (the scene's `goals: Lifelong`): in Record, after the tick's moves, every
//! agent standing on its goal is given a new one, uniform over the other free cells of its
//! 4-connected component, drawn from its own seeded stream (`goals.lifelong`, agent id), so a
//! run is the same for any thread count. The next tick's Sync recomputes that agent's
//! distance table; every goal-seeking policy follows the new goal, and `EpisodeStats::goals_reached`
//! counts the arrivals.

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;
use panofleet_engine::rng::{StreamRng, agent_streams};
use rand::RngExt;

/// Hands out lifelong goals when the scene asks for them.
///
/// | system | responsibility |
/// |---|---|
/// | `hand_out_lifelong_goals` | a new goal for every agent on its goal (Record) |
pub struct GoalsPlugin;

/// The goal streams and the free cells of each component of the grid they were drawn on.
#[derive(Resource)]
pub struct LifelongGoals {
    rngs: Vec<StreamRng>,
    /// The occupancy grid version the components belong to.
    version: Option<u64>,
    component: Vec<u32>,
    cells: Vec<Vec<Cell>>,
}

impl Plugin for GoalsPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        if sim.scene().goals != GoalSource::Lifelong {
            return Ok(());
        }
        let seed = sim.scene().seed;
        let n = sim.instance().agents.starts.len();
        sim.insert_resource(LifelongGoals {
            rngs: agent_streams(seed, "goals.lifelong", n),
            version: None,
            component: Vec::new(),
            cells: Vec::new(),
        });
        sim.add_systems(SimSystems::Record, hand_out_lifelong_goals);
        Ok(())
    }

    fn name(&self) -> &str {
        "GoalsPlugin"
    }
}

/// Gives every agent that stands on its goal a new one (see the module documentation).
pub fn hand_out_lifelong_goals(
    grid: Res<OccupancyGrid>,
    mut goals: ResMut<LifelongGoals>,
    mut agents: Query<(&AgentId, &GridPos, &mut Goal)>,
) {
    let goals = &mut *goals;
    if goals.version != Some(grid.version) {
        let (ids, count) = grid.map.components();
        let mut cells = vec![Vec::new(); count as usize];
        for (i, id) in ids.iter().enumerate() {
            if *id != u32::MAX {
                cells[*id as usize].push(grid.map.cell(i));
            }
        }
        goals.component = ids;
        goals.cells = cells;
        goals.version = Some(grid.version);
    }
    // In id order, so that the draws do not depend on the query's iteration order.
    let mut on_goal: Vec<(u32, Cell, Mut<Goal>)> = agents
        .iter_mut()
        .filter(|(_, p, g)| p.0 == g.0)
        .map(|(id, p, g)| (id.0, p.0, g))
        .collect();
    on_goal.sort_by_key(|(id, ..)| *id);
    for (id, at, mut goal) in on_goal {
        if !grid.map.contains(at) {
            continue;
        }
        let label = goals.component[grid.map.index(at)];
        let Some(cells) = goals.cells.get(label as usize) else {
            continue;
        };
        let Ok(own) = cells.binary_search(&at) else {
            continue;
        };
        if cells.len() < 2 {
            continue;
        }
        let k = goals.rngs[id as usize].random_range(0..cells.len() as u32 - 1) as usize;
        goal.0 = cells[if k >= own { k + 1 } else { k }];
    }
}
