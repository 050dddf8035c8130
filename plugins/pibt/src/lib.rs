//! The PIBT policy (Okumura et al., "Priority Inheritance with Backtracking for Iterative
//! Multi-agent Path Finding", IJCAI 2019 / AIJ 2022): every tick, agents choose their next cell
//! in priority order (ticks away from the goal, reset on the goal, seeded tie-breaks), with
//! priority inheritance and backtracking. `policy: Pibt()` in scenes; `Pibt(swap: true)` adds
//! the corridor swap technique of LaCAM* (IJCAI 2023).
//!
//! The core is reusable: [`ConfigGenerator`] makes one configuration from another under
//! optional fixed moves (LaCAM's configuration generator), with candidates ranked by distance
//! or given per agent; [`PibtStepper`] runs it online; [`CollisionShield`] is CS-PIBT
//! (ICAPS 2024), which turns a learnt policy's action scores into a conflict-free joint action.

pub mod generator;
pub mod graph;
pub mod shield;
pub mod stepper;

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;
use serde::Deserialize;

pub use generator::{
    AgentStreams, CellRanking, ConfigGenerator, PlanningProblem, Ranking, SharedStream, TieBreak,
};
pub use graph::{GridGraph, NONE};
pub use shield::{
    ActionOrdering, CollisionShield, ShieldConfig, ShieldCounts, ShieldPriorities, order_actions,
};
pub use stepper::{PibtStepper, advance_order};

/// Settings as written in a scene: `policy: Pibt()` or `Pibt(swap: true)`.
#[derive(Deserialize, Debug, Clone, Copy, Default, PartialEq, Eq)]
#[serde(rename = "Pibt", deny_unknown_fields)]
pub struct PibtSettings {
    /// Use the swap technique of LaCAM* (IJCAI 2023, §5) so that two agents meeting head-on in
    /// a corridor back out to a branch and pass (default false: PIBT as published).
    #[serde(default)]
    pub swap: bool,
}

/// Registers `Pibt` for scene files.
pub struct PibtPolicy;

impl PolicyFactory for PibtPolicy {
    fn name(&self) -> &'static str {
        "Pibt"
    }

    fn summary(&self) -> &'static str {
        "priority inheritance with backtracking, one configuration per tick"
    }

    fn plugin(
        &self,
        spec: &PolicySpec,
        _context: &PolicyContext,
    ) -> Result<Box<dyn Plugin>, PolicyRefusal> {
        let settings: PibtSettings = spec.settings().map_err(|e| {
            PolicyRefusal::bad_settings("Pibt", &e, "`Pibt()` or `Pibt(swap: true)`")
        })?;
        Ok(Box::new(PibtPlugin { settings }))
    }
}

/// Adds the PIBT decision system.
///
/// | system | responsibility |
/// |---|---|
/// | `choose_pibt_actions` | one conflict-free joint action per tick (Decide) |
pub struct PibtPlugin {
    /// Settings.
    pub settings: PibtSettings,
}

/// The online planner of the PIBT policy.
#[derive(Resource)]
pub struct PibtState(pub PibtStepper);

impl Plugin for PibtPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let seed = sim.scene().seed;
        let n = sim.instance().agents.starts.len();
        sim.insert_resource(PibtState(PibtStepper::new(n, seed, self.settings.swap)));
        sim.add_systems(SimSystems::Decide, choose_pibt_actions);
        Ok(())
    }

    fn name(&self) -> &str {
        "PibtPlugin"
    }
}

/// PIBT's joint action into [`Actions`].
pub fn choose_pibt_actions(
    index: Res<AgentIndex>,
    grid: Res<OccupancyGrid>,
    distances: Res<GoalDistances>,
    mut state: ResMut<PibtState>,
    mut actions: ResMut<Actions>,
) {
    state.0.step_world(&index, &grid, &distances, &mut actions);
}
