//! Talk stage bookkeeping: whom each agent requests from — the decision causal unit's rule
//! (thesis eq. 2.1, DCC) or DHC-style broadcast to the nearest agents in view — the
//! receiver-grouped sender lists of the request and reply rounds, and the request-reply pairs
//! exchanged this tick and over the episode. Policies that communicate (the DCC plugin) fill
//! [`CommunicationLog`]; metrics read it.

use bevy_ecs::prelude::*;
use panofleet_engine::grid::Cell;
use serde::{Deserialize, Serialize};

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

/// Whom an agent requests from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum CommunicationScope {
    /// The decision causal unit (DCC, thesis eq. 2.1): the neighbours whose removal from the
    /// observation changes the agent's greedy action.
    #[default]
    Causal,
    /// DHC-style broadcast: the nearest agents in view (at most [`BROADCAST_LIMIT`]), with no
    /// causal selection.
    Broadcast,
}

/// How many neighbours an agent talks to under [`CommunicationScope::Broadcast`] (DHC's
/// `max_comm_agents`).
pub const BROADCAST_LIMIT: usize = 3;

/// Eq. 2.1: appends the pairs (i, j), j in i's neighbour list, for which `without[k]` (the
/// greedy action of i's observation with neighbour j removed, k the index of j in the flat
/// neighbour list) differs from `own[i]` (i's greedy action on its full observation).
/// `offsets`/`neighbours` is the CSR neighbour list of the observation builder.
pub fn causal_requests(
    offsets: &[u32],
    neighbours: &[u32],
    own: &[u8],
    without: &[u8],
    out: &mut Vec<(u32, u32)>,
) {
    for i in 0..offsets.len().saturating_sub(1) {
        for k in offsets[i] as usize..offsets[i + 1] as usize {
            if without[k] != own[i] {
                out.push((i as u32, neighbours[k]));
            }
        }
    }
}

/// DHC-style broadcast: appends, for every agent i, the pairs (i, j) for the `limit` neighbours
/// nearest to i (squared Euclidean distance between cells; ties go to the lower id), in
/// ascending j.
pub fn nearest_requests(
    offsets: &[u32],
    neighbours: &[u32],
    positions: &[Cell],
    limit: usize,
    out: &mut Vec<(u32, u32)>,
) {
    let mut chosen: Vec<(i32, u32)> = Vec::with_capacity(16);
    for i in 0..offsets.len().saturating_sub(1) {
        let p = positions[i];
        chosen.clear();
        chosen.extend(
            neighbours[offsets[i] as usize..offsets[i + 1] as usize]
                .iter()
                .map(|&j| {
                    let q = positions[j as usize];
                    let (dr, dc) = (q.row - p.row, q.col - p.col);
                    (dr * dr + dc * dc, j)
                }),
        );
        chosen.sort_unstable();
        chosen.truncate(limit);
        chosen.sort_unstable_by_key(|&(_, j)| j);
        out.extend(chosen.iter().map(|&(_, j)| (i as u32, j)));
    }
}

/// One round of messages grouped by receiver: receiver r hears
/// `senders[offsets[r]..offsets[r + 1]]` (ascending ids).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Round {
    /// Offsets into `senders` (agents + 1 entries).
    pub offsets: Vec<usize>,
    /// Sender ids, grouped by receiver.
    pub senders: Vec<u32>,
}

impl Round {
    /// Rebuilds the round for `agents` agents from request pairs (i, j): in the request round
    /// (`reply == false`) i sends to j; in the reply round j answers i.
    pub fn fill(&mut self, pairs: &[(u32, u32)], agents: usize, reply: bool) {
        self.offsets.clear();
        self.offsets.resize(agents + 1, 0);
        let ends = |&(i, j): &(u32, u32)| if reply { (j, i) } else { (i, j) };
        for p in pairs {
            let (_, receiver) = ends(p);
            self.offsets[receiver as usize + 1] += 1;
        }
        for r in 0..agents {
            self.offsets[r + 1] += self.offsets[r];
        }
        self.senders.clear();
        self.senders.resize(pairs.len(), 0);
        let mut next = self.offsets.clone();
        for p in pairs {
            let (sender, receiver) = ends(p);
            self.senders[next[receiver as usize]] = sender;
            next[receiver as usize] += 1;
        }
        for r in 0..agents {
            self.senders[self.offsets[r]..self.offsets[r + 1]].sort_unstable();
        }
    }

    /// The senders that `receiver` hears.
    pub fn senders_of(&self, receiver: usize) -> &[u32] {
        &self.senders[self.offsets[receiver]..self.offsets[receiver + 1]]
    }

    /// Number of messages in the round.
    pub fn len(&self) -> usize {
        self.senders.len()
    }

    /// True when nobody sends.
    pub fn is_empty(&self) -> bool {
        self.senders.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agent_requests_only_from_neighbours_that_change_its_action() {
        // Agent 0 sees 1 and 2; agent 1 sees 0; agent 2 sees nobody.
        let offsets = [0, 2, 3, 3];
        let neighbours = [1, 2, 0];
        let own = [4, 0, 1];
        let without = [4, 2, 0];
        let mut pairs = Vec::new();
        causal_requests(&offsets, &neighbours, &own, &without, &mut pairs);
        assert_eq!(pairs, vec![(0, 2)]);
    }

    #[test]
    fn broadcast_picks_the_three_nearest_with_ties_to_the_lower_id() {
        let positions = [
            Cell::new(5, 5),
            Cell::new(5, 7),
            Cell::new(5, 4),
            Cell::new(6, 6),
            Cell::new(4, 5),
            Cell::new(7, 5),
        ];
        let offsets = [0, 5, 5, 5, 5, 5, 5];
        let neighbours = [1, 2, 3, 4, 5];
        let mut pairs = Vec::new();
        nearest_requests(
            &offsets,
            &neighbours,
            &positions,
            BROADCAST_LIMIT,
            &mut pairs,
        );
        // distances²: 1 → 4, 2 → 1, 3 → 2, 4 → 1, 5 → 4.
        assert_eq!(pairs, vec![(0, 2), (0, 3), (0, 4)]);
    }

    #[test]
    fn reply_round_reverses_the_request_round() {
        let pairs = [(0, 2), (1, 2), (2, 0)];
        let mut request = Round::default();
        request.fill(&pairs, 3, false);
        assert_eq!(request.senders_of(2), &[0, 1]);
        assert_eq!(request.senders_of(0), &[2]);
        assert!(request.senders_of(1).is_empty());
        let mut reply = Round::default();
        reply.fill(&pairs, 3, true);
        assert_eq!(reply.senders_of(0), &[2]);
        assert_eq!(reply.senders_of(1), &[2]);
        assert_eq!(reply.senders_of(2), &[0]);
        assert_eq!(reply.len(), 3);
    }
}
