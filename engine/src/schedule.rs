//! The tick: chained system sets run by a single-threaded executor with ambiguity detection
//! on, so the order of every pair of conflicting systems is explicit.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{LogLevel, ScheduleBuildSettings, ScheduleLabel, SingleThreadedExecutor};

/// The stages of one tick, in order.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SimSystems {
    /// Rebuild derived indexes (occupancy grid, agent index, distance tables).
    Sync,
    /// Build observations and neighbour lists.
    Sense,
    /// Choose whom each agent talks to (decision causal unit) and exchange messages.
    Talk,
    /// Choose one action per agent (the policy).
    Decide,
    /// Resolve moves with the grid rules; move robot bodies continuously; rewards.
    Move,
    /// Sample IMUs along the trajectory; capture 360° / perspective images.
    Sense360,
    /// Integrate captures into the map.
    Map,
    /// Metrics, episode end, trajectory and log sinks.
    Record,
}

/// Brackets around the policy's stages (Talk and Decide) that time them.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum PolicyClockSystems {
    Start,
    Stop,
}

/// The label of the tick schedule.
#[derive(ScheduleLabel, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Tick;

/// An empty tick schedule with the sets chained and ambiguity detection set to error.
pub fn tick_schedule() -> Schedule {
    let mut schedule = Schedule::new(Tick);
    schedule.set_executor(SingleThreadedExecutor::new());
    schedule.set_build_settings(ScheduleBuildSettings {
        ambiguity_detection: LogLevel::Error,
        ..Default::default()
    });
    schedule.configure_sets(
        (
            SimSystems::Sync,
            SimSystems::Sense,
            PolicyClockSystems::Start,
            SimSystems::Talk,
            SimSystems::Decide,
            PolicyClockSystems::Stop,
            SimSystems::Move,
            SimSystems::Sense360,
            SimSystems::Map,
            SimSystems::Record,
        )
            .chain(),
    );
    schedule
}
