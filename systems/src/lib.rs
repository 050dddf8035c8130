//! panofleet-systems: the built-in systems, one module per concern — observation,
//! communication bookkeeping, movement (grid rules, continuous motion, physics), rendering,
//! mapping (TSDF fusion, marching cubes, reconstruction metrics), and metrics.

pub mod communication;
pub mod inference;
pub mod mapping;
pub mod metrics;
pub mod movement;
pub mod observation;
pub mod render;
pub mod sensors;
pub mod validation;

use panofleet_engine::prelude::{Plugin, PluginGroup};

/// The systems every simulation runs.
///
/// | plugin | responsibility |
/// |---|---|
/// | [`observation::ObservationPlugin`] | observation buffer and neighbour lists (Sense) |
/// | [`movement::MovementPlugin`] | grid rules, rewards, continuous motion, physical contacts (Move) |
/// | [`metrics::MetricsPlugin`] | lower bound, communication log, trajectory log (Record) |
/// | [`sensors::ImuPlugin`] | the scene's IMUs: gyro, accel, mag along the trajectory, noise, two-stage interpolation (Sense360) |
pub struct CorePlugins;

impl PluginGroup for CorePlugins {
    fn plugins(self) -> Vec<Box<dyn Plugin>> {
        vec![
            Box::new(observation::ObservationPlugin),
            Box::new(movement::MovementPlugin),
            Box::new(sensors::ImuPlugin),
            Box::new(metrics::MetricsPlugin),
        ]
    }
}
