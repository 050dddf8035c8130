//! Training the DCC policy (thesis §2.4–2.5; the DCC/DHC training recipe): curriculum
//! instances played in ECS worlds with the DCC runtime, LaCAM expert episodes and DAgger labels
//! for imitation (DQfD large-margin + n-step TD loss), DQN in rounds with ε-greedy actor
//! threads and optional demonstrations, prioritized replay, GRU burn-in and a periodically
//! copied target network (eq. 2.5), on a burn model that mirrors the runtime network (feature
//! `burn`).
//!
//! | module | what |
//! |---|---|
//! | [`config`] | the RON training config (plugins/dcc/configs/) with located errors |
//! | [`curriculum`] | DCC's curriculum of (agents, map side) settings, triangular densities |
//! | [`team`] | one agent's tick: its communication team, observations, states, masks |
//! | [`episodes`] | playing curriculum instances in ECS worlds (network, LaCAM, or DAgger driving) |
//! | [`replay`] | prioritized replay of agent sequences, n-step returns, checkpoint file |
//! | `model` | the burn DCC network, to and from [`panofleet_dcc::DccWeights`] (feature `burn`) |
//! | `learner` | losses, Adam, gradient clipping, target network (feature `burn`) |
//! | `train` | the training loop: stages, actors, checkpoints, CSV log, plots (feature `burn`) |

pub mod config;
pub mod curriculum;
pub mod episodes;
#[cfg(feature = "burn")]
pub mod learner;
#[cfg(feature = "burn")]
pub mod model;
pub mod replay;
pub mod team;
#[cfg(feature = "burn")]
pub mod train;

pub use config::{ConfigError, TrainConfig};
