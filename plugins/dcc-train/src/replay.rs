//! Prioritized experience replay (Schaul et al. 2016; as in DHC/DCC: α 0.6, β 0.4) of
//! recorded agent sequences: a ring of transition slots, each one tick t of a sequence, with
//! a sum tree over priorities^α, proportional sampling and importance weights; and the n-step
//! return of a transition (eq. 2.5's R_t). A buffer saves to and loads from a checkpoint file
//! bit for bit (sequences, slots, priorities, ring position), so that a resumed DQN stage
//! samples exactly what an uninterrupted one would.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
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

/// A replay file that cannot be written or read back.
#[derive(Debug, thiserror::Error)]
#[error("{file}: replay buffer: {message}; delete the checkpoint folder to start afresh")]
pub struct ReplayFileError {
    /// The file.
    pub file: PathBuf,
    /// What is wrong (with the byte offset for damaged files).
    pub message: String,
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

const MAGIC: &[u8; 8] = b"PFREPLAY";
const VERSION: u32 = 1;

/// FNV-1a over the payload: a damaged file is refused instead of read wrongly.
fn checksum(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], String> {
        if self.bytes.len() - self.at < n {
            return Err(format!(
                "truncated at byte {} (reading {what}, {n} bytes wanted, {} left)",
                self.at,
                self.bytes.len() - self.at
            ));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }
    fn u16(&mut self, what: &str) -> Result<u16, String> {
        Ok(u16::from_le_bytes(
            self.take(2, what)?.try_into().expect("2 bytes"),
        ))
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, what)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self, what: &str) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8 bytes"),
        ))
    }
    fn f32(&mut self, what: &str) -> Result<f32, String> {
        Ok(f32::from_bits(self.u32(what)?))
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64(what)?))
    }
    /// A count that must not exceed `max` (a damaged count would otherwise allocate wildly).
    fn count(&mut self, max: usize, what: &str) -> Result<usize, String> {
        let at = self.at;
        let n = self.u64(what)? as usize;
        if n > max {
            return Err(format!(
                "{what} {n} at byte {at} is larger than possible ({max})"
            ));
        }
        Ok(n)
    }
}

fn put_step(out: &mut Vec<u8>, s: &TeamStep) {
    out.extend((s.observations.len() as u64).to_le_bytes());
    out.extend(&s.observations);
    out.extend((s.hidden.len() as u64).to_le_bytes());
    for h in &s.hidden {
        out.extend(h.to_le_bytes());
    }
    out.extend((s.last_actions.len() as u64).to_le_bytes());
    out.extend(&s.last_actions);
    for &(r, c) in &s.offsets {
        out.extend([r as u8, c as u8]);
    }
    out.extend((s.pairs.len() as u64).to_le_bytes());
    for &(i, j) in &s.pairs {
        out.extend([i, j]);
    }
    out.extend([s.action, s.expert]);
    out.extend(s.reward.to_bits().to_le_bytes());
}

fn get_step(r: &mut Reader) -> Result<TeamStep, String> {
    let left = r.bytes.len();
    let n = r.count(left, "observation bytes")?;
    let observations = r.take(n, "observations")?.to_vec();
    let n = r.count(left / 2, "hidden values")?;
    let hidden = (0..n)
        .map(|_| r.u16("hidden state"))
        .collect::<Result<Vec<_>, _>>()?;
    let m = r.count(255, "team members")?;
    let last_actions = r.take(m, "last actions")?.to_vec();
    let offsets = (0..m)
        .map(|_| Ok((r.u8("offset")? as i8, r.u8("offset")? as i8)))
        .collect::<Result<Vec<_>, String>>()?;
    let p = r.count(left / 2, "pairs")?;
    let pairs = (0..p)
        .map(|_| Ok((r.u8("pair")?, r.u8("pair")?)))
        .collect::<Result<Vec<_>, String>>()?;
    Ok(TeamStep {
        observations,
        hidden,
        last_actions,
        offsets,
        pairs,
        action: r.u8("action")?,
        expert: r.u8("expert action")?,
        reward: r.f32("reward")?,
    })
}

impl Replay {
    /// The buffer as bytes: header, the distinct sequences, then every slot (sequence index,
    /// tick, return, discount, priority), then a checksum.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend(MAGIC);
        out.extend(VERSION.to_le_bytes());
        out.extend((self.slots.len() as u64).to_le_bytes());
        for v in [self.next as u64, self.len as u64, self.added] {
            out.extend(v.to_le_bytes());
        }
        out.extend(self.max_priority.to_bits().to_le_bytes());
        out.extend(self.alpha.to_bits().to_le_bytes());
        let mut index: HashMap<*const Sequence, u64> = HashMap::new();
        let mut sequences: Vec<&Arc<Sequence>> = Vec::new();
        for tr in self.slots.iter().flatten() {
            index.entry(Arc::as_ptr(&tr.sequence)).or_insert_with(|| {
                sequences.push(&tr.sequence);
                sequences.len() as u64 - 1
            });
        }
        out.extend((sequences.len() as u64).to_le_bytes());
        for seq in &sequences {
            out.push(seq.terminal as u8);
            out.extend((seq.steps.len() as u64).to_le_bytes());
            for s in &seq.steps {
                put_step(&mut out, s);
            }
        }
        for (slot, tr) in self.slots.iter().enumerate() {
            match tr {
                None => out.push(0),
                Some(tr) => {
                    out.push(1);
                    out.extend(index[&Arc::as_ptr(&tr.sequence)].to_le_bytes());
                    out.extend((tr.t as u64).to_le_bytes());
                    out.extend(tr.reward.to_bits().to_le_bytes());
                    out.extend(tr.discount.to_bits().to_le_bytes());
                    out.extend(self.tree.get(slot).to_bits().to_le_bytes());
                }
            }
        }
        let sum = checksum(&out);
        out.extend(sum.to_le_bytes());
        out
    }

    /// A buffer from [`Replay::to_bytes`]; `Err` names what is damaged and where.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        if bytes.len() < MAGIC.len() + 12 || &bytes[..MAGIC.len()] != MAGIC {
            return Err("not a panofleet replay file (bad magic)".into());
        }
        let (payload, sum) = bytes.split_at(bytes.len() - 8);
        if checksum(payload) != u64::from_le_bytes(sum.try_into().expect("8 bytes")) {
            return Err("checksum mismatch: the file is damaged or was cut short".into());
        }
        let mut r = Reader {
            bytes: payload,
            at: MAGIC.len(),
        };
        let version = r.u32("version")?;
        if version != VERSION {
            return Err(format!("version {version}, this build reads {VERSION}"));
        }
        let capacity = r.count(payload.len(), "capacity")?;
        if capacity == 0 {
            return Err("capacity 0".into());
        }
        let next = r.count(capacity - 1, "ring position")?;
        let len = r.count(capacity, "length")?;
        let added = r.u64("added")?;
        let max_priority = r.f64("max priority")?;
        let alpha = r.f64("alpha")?;
        let n = r.count(capacity, "sequences")?;
        let mut sequences = Vec::with_capacity(n);
        for _ in 0..n {
            let terminal = r.u8("terminal flag")? != 0;
            let steps = r.count(payload.len(), "ticks")?;
            let steps = (0..steps)
                .map(|_| get_step(&mut r))
                .collect::<Result<Vec<_>, _>>()?;
            sequences.push(Arc::new(Sequence { steps, terminal }));
        }
        let mut replay = Self::new(capacity, alpha);
        replay.next = next;
        replay.len = len;
        replay.added = added;
        replay.max_priority = max_priority;
        for slot in 0..capacity {
            if r.u8("slot flag")? == 0 {
                continue;
            }
            let at = r.at;
            let seq = r.u64("sequence index")? as usize;
            let t = r.u64("tick")? as usize;
            let Some(sequence) = sequences.get(seq).cloned() else {
                return Err(format!("slot {slot} at byte {at}: sequence {seq} of {n}"));
            };
            if t >= sequence.steps.len() {
                return Err(format!(
                    "slot {slot} at byte {at}: tick {t} past its sequence"
                ));
            }
            let reward = r.f32("return")?;
            let discount = r.f32("discount")?;
            replay.tree.set(slot, r.f64("priority")?);
            replay.slots[slot] = Some(Transition {
                sequence,
                t,
                reward,
                discount,
            });
        }
        if r.at != payload.len() {
            return Err(format!(
                "{} unread bytes at byte {}",
                payload.len() - r.at,
                r.at
            ));
        }
        Ok(replay)
    }

    /// Writes the buffer to `file` (through a temporary file and a rename).
    pub fn save(&self, file: &Path) -> Result<(), ReplayFileError> {
        panofleet_engine::io::write_bytes_atomic(file, &self.to_bytes()).map_err(|e| {
            ReplayFileError {
                file: file.to_path_buf(),
                message: e.to_string(),
            }
        })
    }

    /// Reads a buffer written by [`Replay::save`].
    pub fn load(file: &Path) -> Result<Self, ReplayFileError> {
        let err = |message: String| ReplayFileError {
            file: file.to_path_buf(),
            message,
        };
        let bytes = std::fs::read(file).map_err(|e| err(e.to_string()))?;
        Self::from_bytes(&bytes).map_err(err)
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
    fn a_saved_buffer_reads_back_bit_for_bit_and_damage_is_refused() {
        let mut r = Replay::new(5, 0.6);
        for k in 0..3 {
            let mut steps: Vec<TeamStep> = (0..3).map(|i| step(-0.075 * i as f32)).collect();
            steps[1].observations = vec![1, 0, 1, k];
            steps[1].hidden = vec![0x3f80, 0xbf00];
            steps[1].pairs = vec![(0, 1), (1, 0)];
            steps[1].offsets = vec![(-3, 4)];
            r.add_sequence(
                Sequence {
                    steps,
                    terminal: k != 1,
                },
                2,
                0.99,
            );
        }
        r.update_priorities(&[0, 3], &[2.5, 0.1]);
        let bytes = r.to_bytes();
        let back = Replay::from_bytes(&bytes).unwrap();
        assert_eq!(back.to_bytes(), bytes);
        assert_eq!((back.len(), back.added()), (r.len(), r.added()));
        let (mut a, mut b) = (stream(1, "t", 0), stream(1, "t", 0));
        let (x, y) = (r.sample(4, 0.4, &mut a), back.sample(4, 0.4, &mut b));
        assert_eq!(x.slots, y.slots);
        assert_eq!(x.weights, y.weights);
        assert_eq!(x.transitions[0].state(), y.transitions[0].state());
        let cut = &bytes[..bytes.len() - 20];
        assert!(Replay::from_bytes(cut).err().unwrap().contains("checksum"));
        let mut flipped = bytes.clone();
        flipped[40] ^= 0x10;
        assert!(Replay::from_bytes(&flipped).is_err());
        assert!(
            Replay::from_bytes(b"hello")
                .err()
                .unwrap()
                .contains("magic")
        );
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
