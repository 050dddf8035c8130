//! Talk stage bookkeeping: the request-reply pairs agents exchanged this tick and over the
//! episode. Policies that communicate (the DCC plugin) fill [`CommunicationLog`]; metrics
//! read it.

use bevy_ecs::prelude::*;

/// Request-reply pairs: agent i requested from agent j (and j replied).
#[derive(Resource, Clone, Debug, Default)]
pub struct CommunicationLog {
    /// Pairs (i, j) of the last tick, ascending.
    pub last_tick: Vec<(u32, u32)>,
    /// Pairs over the episode.
    pub total_pairs: u64,
}

impl CommunicationLog {
    /// Replaces the last tick's pairs and adds them to the total.
    pub fn record(&mut self, pairs: impl IntoIterator<Item = (u32, u32)>) {
        self.last_tick.clear();
        self.last_tick.extend(pairs);
        self.total_pairs += self.last_tick.len() as u64;
    }
}
