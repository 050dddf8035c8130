//! Prioritized experience replay (Schaul et al. 2016; as in DHC/DCC: α 0.6, β 0.4) of
//! recorded agent sequences: a ring of transition slots, each one tick t of a sequence, with
//! a sum tree over priorities^α, proportional sampling and importance weights; and the n-step
//! return of a transition (eq. 2.5's R_t).

use std::sync::Arc;

use rand::RngExt;

use crate::team::TeamStep;

/// One recorded agent's ticks of one episode.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The ticks.
    pub steps: Vec<TeamStep>,
    /// The episode ended solved after its last tick (no bootstrap beyond it).
    pub terminal: bool,
}

/// A transition picked for learning: tick `t` of `sequence`, with its n-step return.
#[derive(Clone, Debug)]
pub struct Transition {
    /// The sequence.
    pub sequence: Arc<Sequence>,
    /// The tick.
    pub t: usize,
    /// Σ_{k<n} γ^k r_{t+k} (rewards past a terminal tick are 0).
    pub reward: f32,
    /// γ^n when the return bootstraps from tick t + n, else 0.
    pub discount: f32,
}

impl Transition {
    /// The n-step transition at tick `t`, or `None` when the sequence was cut off (time limit)
    /// before t + n, so there is no state to bootstrap from.
    pub fn new(sequence: Arc<Sequence>, t: usize, n: usize, gamma: f32) -> Option<Self> {
        let len = sequence.steps.len();
        if t >= len {
            return None;
        }
        let mut reward = 0.0;
        let mut g = 1.0;
        for k in 0..n {
            if t + k >= len {
                break;
            }
            reward += g * sequence.steps[t + k].reward;
            g *= gamma;
        }
        let discount = if t + n < len {
            g
        } else if sequence.terminal {
            0.0
        } else {
            return None;
        };
        Some(Self {
            sequence,
            t,
            reward,
            discount,
        })
    }

    /// The trained tick.
    pub fn state(&self) -> &TeamStep {
        &self.sequence.steps[self.t]
    }

    /// The tick bootstrapped from (t + n), when the return bootstraps.
    pub fn next_state(&self, n: usize) -> Option<&TeamStep> {
        (self.discount > 0.0).then(|| &self.sequence.steps[self.t + n])
    }
}

/// Sum tree over slot priorities.
#[derive(Clone, Debug)]
struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    fn new(capacity: usize) -> Self {
        let leaves = capacity.next_power_of_two();
        Self {
            leaves,
            nodes: vec![0.0; 2 * leaves],
        }
    }

    fn set(&mut self, slot: usize, value: f64) {
        let mut i = slot + self.leaves;
        self.nodes[i] = value;
        while i > 1 {
            i /= 2;
            self.nodes[i] = self.nodes[2 * i] + self.nodes[2 * i + 1];
        }
    }

    fn get(&self, slot: usize) -> f64 {
        self.nodes[slot + self.leaves]
    }

    fn total(&self) -> f64 {
        self.nodes[1]
    }

    /// The slot whose prefix-sum interval holds `mass`.
    fn find(&self, mut mass: f64) -> usize {
        let mut i = 1;
        while i < self.leaves {
            let left = self.nodes[2 * i];
            if mass < left {
                i *= 2;
            } else {
                mass -= left;
                i = 2 * i + 1;
            }
        }
        i - self.leaves
    }
}

/// The replay buffer.
pub struct Replay {
    slots: Vec<Option<Transition>>,
    tree: SumTree,
    next: usize,
    len: usize,
    added: u64,
    max_priority: f64,
    alpha: f64,
}

/// A sampled batch: slots (to update priorities), transitions and importance weights.
pub struct Batch {
    /// Slot of each sample.
    pub slots: Vec<usize>,
    /// The transitions.
    pub transitions: Vec<Transition>,
    /// Importance-sampling weights (N·P(i))^−β / max.
    pub weights: Vec<f32>,
}

impl Replay {
    /// An empty buffer of `capacity` transitions with priority exponent `alpha`.
    pub fn new(capacity: usize, alpha: f64) -> Self {
        Self {
            slots: vec![None; capacity],
            tree: SumTree::new(capacity),
            next: 0,
            len: 0,
            added: 0,
            max_priority: 1.0,
            alpha,
        }
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Transitions added since creation.
    pub fn added(&self) -> u64 {
        self.added
    }

    /// Adds every n-step transition of a sequence at the highest priority seen so far,
    /// overwriting the oldest slots when full.
    pub fn add_sequence(&mut self, sequence: Sequence, n: usize, gamma: f32) {
        let seq = Arc::new(sequence);
        for t in 0..seq.steps.len() {
            if let Some(tr) = Transition::new(seq.clone(), t, n, gamma) {
                let slot = self.next;
                self.slots[slot] = Some(tr);
                self.tree.set(slot, self.max_priority.powf(self.alpha));
                self.next = (self.next + 1) % self.slots.len();
                self.len = (self.len + 1).min(self.slots.len());
                self.added += 1;
            }
        }
    }

    /// Samples `size` transitions in proportion to priority^α; importance weights with `beta`.
    pub fn sample(&self, size: usize, beta: f64, rng: &mut impl rand::Rng) -> Batch {
        let total = self.tree.total();
        let mut batch = Batch {
            slots: Vec::with_capacity(size),
            transitions: Vec::with_capacity(size),
            weights: Vec::with_capacity(size),
        };
        if self.len == 0 || total <= 0.0 {
            return batch;
        }
        // Stratified: one draw in each of `size` equal segments of the total mass.
        let segment = total / size as f64;
        let mut min_p = f64::INFINITY;
        let mut probs = Vec::with_capacity(size);
        for k in 0..size {
            let mass = (k as f64 + rng.random::<f64>()) * segment;
            let mut slot = self.tree.find(mass.min(total * (1.0 - 1e-12)));
            if self.slots.get(slot).is_none_or(|s| s.is_none()) {
                slot = (self.next + self.slots.len() - 1) % self.slots.len();
            }
            let p = self.tree.get(slot) / total;
            min_p = min_p.min(p);
            probs.push(p);
            batch.slots.push(slot);
            batch
                .transitions
                .push(self.slots[slot].clone().expect("filled slot"));
        }
        let n = self.len as f64;
        let max_w = (n * min_p).powf(-beta);
        batch.weights = probs
            .iter()
            .map(|&p| ((n * p).powf(-beta) / max_w) as f32)
            .collect();
        batch
    }

    /// Sets new priorities (|TD error| + ε) of sampled slots.
    pub fn update_priorities(&mut self, slots: &[usize], errors: &[f32]) {
        for (&slot, &e) in slots.iter().zip(errors) {
            let p = (e.abs() as f64) + 1e-6;
            self.max_priority = self.max_priority.max(p);
            self.tree.set(slot, p.powf(self.alpha));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use panofleet_engine::rng::stream;

    fn step(reward: f32) -> TeamStep {
        TeamStep {
            observations: vec![],
            hidden: vec![],
            last_actions: vec![5],
            offsets: vec![(0, 0)],
            pairs: vec![],
            action: 4,
            expert: 4,
            reward,
        }
    }

    #[test]
    fn n_step_returns_bootstrap_or_stop_at_the_terminal_tick() {
        let seq = Arc::new(Sequence {
            steps: vec![step(-0.075), step(-0.075), step(3.0)],
            terminal: true,
        });
        let t0 = Transition::new(seq.clone(), 0, 2, 0.99).unwrap();
        assert!((t0.reward - (-0.075 - 0.99 * 0.075)).abs() < 1e-6);
        assert!((t0.discount - 0.99 * 0.99).abs() < 1e-6);
        let t1 = Transition::new(seq.clone(), 1, 2, 0.99).unwrap();
        assert!((t1.reward - (-0.075 + 0.99 * 3.0)).abs() < 1e-6);
        assert_eq!(t1.discount, 0.0);
        let cut = Arc::new(Sequence {
            steps: seq.steps.clone(),
            terminal: false,
        });
        assert!(Transition::new(cut, 1, 2, 0.99).is_none());
    }

    #[test]
    fn high_priority_slots_are_sampled_more_and_weighted_less() {
        let mut r = Replay::new(8, 1.0);
        let steps: Vec<TeamStep> = (0..4).map(|_| step(0.0)).collect();
        r.add_sequence(
            Sequence {
                steps,
                terminal: true,
            },
            1,
            0.99,
        );
        assert_eq!(r.len(), 4);
        r.update_priorities(&[0, 1, 2, 3], &[9.0, 1.0, 1.0, 1.0]);
        let mut rng = stream(0, "test", 0);
        let mut hits = [0usize; 4];
        for _ in 0..200 {
            let b = r.sample(4, 0.4, &mut rng);
            for (&s, &w) in b.slots.iter().zip(&b.weights) {
                hits[s] += 1;
                if s == 0 {
                    assert!(w < 1.0);
                }
            }
        }
        assert!(hits[0] > 2 * hits[1], "{hits:?}");
    }

    #[test]
    fn a_full_buffer_overwrites_the_oldest_slots() {
        let mut r = Replay::new(3, 0.6);
        for _ in 0..2 {
            let steps: Vec<TeamStep> = (0..2).map(|_| step(0.0)).collect();
            r.add_sequence(
                Sequence {
                    steps,
                    terminal: true,
                },
                1,
                0.99,
            );
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.added(), 4);
    }
}
