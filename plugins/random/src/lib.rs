//! The random policy: every agent draws one of the five actions uniformly from its own seeded
//! stream each tick — the baseline of learned policies and the workload of environment
//! throughput measurements (as POGEMA's and the reference DCC environment's are measured).

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;
use panofleet_engine::rng::{StreamRng, agent_streams};
use rand::RngExt;
use serde::Deserialize;

/// Settings as written in a scene: `policy: Random()`.
#[derive(Deserialize, Debug, Clone, Copy, Default)]
#[serde(rename = "Random", deny_unknown_fields)]
pub struct RandomSettings {
    /// Also build observations each tick (as a learned policy would), for throughput runs.
    #[serde(default)]
    pub observe: bool,
}

/// Registers `Random` for scene files.
pub struct RandomPolicy;

impl PolicyFactory for RandomPolicy {
    fn name(&self) -> &'static str {
        "Random"
    }

    fn summary(&self) -> &'static str {
        "uniformly random actions from seeded per-agent streams"
    }

    fn plugin(
        &self,
        spec: &PolicySpec,
        _context: &PolicyContext,
    ) -> Result<Box<dyn Plugin>, PolicyRefusal> {
        let settings: RandomSettings = spec.settings().map_err(|e| {
            PolicyRefusal::bad_settings("Random", &e, "`Random()` or `Random(observe: true)`")
        })?;
        Ok(Box::new(RandomPlugin { settings }))
    }
}

/// Adds the random decision system.
///
/// | system | responsibility |
/// |---|---|
/// | `choose_random_actions` | one uniform action per agent (Decide) |
pub struct RandomPlugin {
    /// Settings.
    pub settings: RandomSettings,
}

/// Per-agent streams.
#[derive(Resource)]
pub struct RandomState {
    rngs: Vec<StreamRng>,
}

impl Plugin for RandomPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let seed = sim.scene().seed;
        let n = sim.instance().agents.starts.len();
        sim.insert_resource(RandomState {
            rngs: agent_streams(seed, "random.actions", n),
        });
        if self.settings.observe {
            sim.enable_observations();
        }
        sim.add_systems(SimSystems::Decide, choose_random_actions);
        Ok(())
    }

    fn name(&self) -> &str {
        "RandomPlugin"
    }
}

/// Draws every agent's action.
pub fn choose_random_actions(mut state: ResMut<RandomState>, mut actions: ResMut<Actions>) {
    for (a, rng) in actions.0.iter_mut().zip(state.rngs.iter_mut()) {
        *a = Action::ALL[rng.random_range(0..5u32) as usize];
    }
}
