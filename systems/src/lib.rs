//! panofleet-systems: the built-in stages of the tick, one module per stage — observation
//! (Sense), communication bookkeeping (Talk), movement (Move: grid rules, continuous motion,
//! physics), sensors (Sense360: IMUs), metrics (Record, with the independent plan validator),
//! lifelong goals (Record).
//! The libraries they stand on (renderer, reconstruction, network kernels) are the crates
//! under `libs/`.

pub mod communication;
pub mod goals;
pub mod metrics;
pub mod movement;
pub mod observation;
pub mod sensors;

use panofleet_engine::prelude::{Plugin, PluginGroup};

/// The systems every simulation runs.
///
/// | plugin | responsibility |
/// |---|---|
/// | [`observation::ObservationPlugin`] | observation buffer and neighbour lists (Sense) |
/// | [`movement::MovementPlugin`] | grid rules, rewards, continuous motion, physical contacts (Move) |
/// | [`metrics::MetricsPlugin`] | lower bound, communication log, trajectory log (Record) |
/// | [`goals::GoalsPlugin`] | lifelong goals, when the scene has `goals: Lifelong` (Record) |
/// | [`sensors::ImuPlugin`] | the scene's IMUs: gyro, accel, mag along the trajectory, noise, two-stage interpolation (Sense360) |
pub struct CorePlugins;

impl PluginGroup for CorePlugins {
    fn plugins(self) -> Vec<Box<dyn Plugin>> {
        vec![
            Box::new(observation::ObservationPlugin),
            Box::new(movement::MovementPlugin),
            Box::new(sensors::ImuPlugin),
            Box::new(metrics::MetricsPlugin),
            Box::new(goals::GoalsPlugin),
        ]
    }
}
