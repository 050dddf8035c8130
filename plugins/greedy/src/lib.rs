//! The greedy policy: each agent steps along a shortest path to its goal (ties broken by a
//! seeded per-agent stream) and waits when the next cell is held by another agent. It needs
//! no observation and no training, so `panofleet run` works before any learned policy does;
//! docs/writing-a-policy.md walks through this file as the worked example.

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;
use panofleet_engine::rng::{StreamRng, agent_streams};
use rand::RngExt;
use serde::Deserialize;

/// Settings as written in a scene: `policy: Greedy()`.
#[derive(Deserialize, Debug, Clone, Copy, Default)]
#[serde(rename = "Greedy", deny_unknown_fields)]
pub struct GreedySettings {
    /// Wait instead of moving when the next cell is held by another agent (default true).
    #[serde(default = "yes")]
    pub wait_when_taken: bool,
}

fn yes() -> bool {
    true
}

/// Registers `Greedy` for scene files.
pub struct GreedyPolicy;

impl PolicyFactory for GreedyPolicy {
    fn name(&self) -> &'static str {
        "Greedy"
    }

    fn summary(&self) -> &'static str {
        "step along a shortest path; wait when the next cell is taken"
    }

    fn plugin(
        &self,
        spec: &PolicySpec,
        _context: &PolicyContext,
    ) -> Result<Box<dyn Plugin>, PolicyRefusal> {
        let settings: GreedySettings = spec.settings().map_err(|e| {
            PolicyRefusal::bad_settings(
                "Greedy",
                &e,
                "`Greedy()` or `Greedy(wait_when_taken: false)`",
            )
        })?;
        Ok(Box::new(GreedyPlugin { settings }))
    }
}

/// Adds the greedy decision system.
///
/// | system | responsibility |
/// |---|---|
/// | `choose_greedy_actions` | one shortest-path action per agent (Decide) |
pub struct GreedyPlugin {
    /// Settings.
    pub settings: GreedySettings,
}

/// Per-agent tie-break streams.
#[derive(Resource)]
pub struct GreedyState {
    settings: GreedySettings,
    rngs: Vec<StreamRng>,
}

impl Plugin for GreedyPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let seed = sim.scene().seed;
        let n = sim.instance().agents.starts.len();
        let rngs = agent_streams(seed, "greedy.tiebreak", n);
        sim.insert_resource(GreedyState {
            settings: self.settings,
            rngs,
        });
        sim.add_systems(SimSystems::Decide, choose_greedy_actions);
        Ok(())
    }

    fn name(&self) -> &str {
        "GreedyPlugin"
    }
}

/// The greedy action of every agent into [`Actions`].
pub fn choose_greedy_actions(
    index: Res<AgentIndex>,
    grid: Res<OccupancyGrid>,
    distances: Res<GoalDistances>,
    mut state: ResMut<GreedyState>,
    mut actions: ResMut<Actions>,
) {
    let state = &mut *state;
    for i in 0..index.len() {
        let p = index.positions[i];
        let table = &distances.tables[i];
        let here = table.get(p);
        let mut best = [Action::Stay; 4];
        let mut count = 0;
        for a in Action::MOVES {
            let q = p.step(a);
            if table.get(q) < here {
                best[count] = a;
                count += 1;
            }
        }
        let mut a = if count == 0 {
            Action::Stay
        } else if count == 1 {
            best[0]
        } else {
            best[state.rngs[i].random_range(0..count as u32) as usize]
        };
        if state.settings.wait_when_taken && a != Action::Stay {
            let q = p.step(a);
            if index.cell_agent[grid.map.index(q)] != AgentIndex::NONE {
                a = Action::Stay;
            }
        }
        actions.0[i] = a;
    }
}
