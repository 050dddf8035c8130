//! Seeded random streams: every random draw comes from a ChaCha8 stream derived from
//! (scene seed, purpose, stable id), so results do not depend on thread count or draw order
//! across purposes.

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The random generator type of every stream.
pub type StreamRng = ChaCha8Rng;

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a hash of a purpose string (stable across platforms and releases).
pub fn purpose_hash(purpose: &str) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in purpose.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The stream for `purpose` (e.g. `"map"`, `"greedy.tiebreak"`) and a stable `id`
/// (an agent index, an episode number, a sensor id) under `seed`.
pub fn stream(seed: u64, purpose: &str, id: u64) -> StreamRng {
    let mut state =
        seed ^ purpose_hash(purpose).rotate_left(17) ^ id.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    let mut bytes = [0u8; 32];
    for chunk in bytes.chunks_exact_mut(8) {
        chunk.copy_from_slice(&splitmix64(&mut state).to_le_bytes());
    }
    ChaCha8Rng::from_seed(bytes)
}

/// One [`stream`] for `purpose` per agent id `0..agents` (per-agent tie-breaks, exploration,
/// random actions, lifelong goals).
pub fn agent_streams(seed: u64, purpose: &str, agents: usize) -> Vec<StreamRng> {
    (0..agents)
        .map(|i| stream(seed, purpose, i as u64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream(7, "map", 0), |r, _| Some(r.next_u64()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream(7, "map", 0), |r, _| Some(r.next_u64()))
            .collect();
        let c: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream(7, "map", 1), |r, _| Some(r.next_u64()))
            .collect();
        let d: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream(7, "agents", 0), |r, _| Some(r.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}

/// Standard normal draws by Marsaglia's polar method (two per accepted pair of uniforms, no
/// trigonometry), from a seeded stream.
#[derive(Clone, Debug)]
pub struct NormalStream {
    rng: StreamRng,
    spare: Option<f64>,
}

impl NormalStream {
    /// Draws from `rng`.
    pub fn new(rng: StreamRng) -> Self {
        Self { rng, spare: None }
    }

    /// A uniform draw in (−1, 1).
    #[inline]
    fn symmetric(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) as f64 + 0.5) * (2.0 / (1u64 << 53) as f64) - 1.0
    }

    /// One N(0, 1) draw.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        loop {
            let u = self.symmetric();
            let v = self.symmetric();
            let s = u * u + v * v;
            if s < 1.0 && s > 0.0 {
                let k = (-2.0 * s.ln() / s).sqrt();
                self.spare = Some(v * k);
                return u * k;
            }
        }
    }

    /// Three independent N(0, 1) draws.
    pub fn next3(&mut self) -> DVec3 {
        DVec3::new(self.sample(), self.sample(), self.sample())
    }
}
