//! The DCC curriculum (thesis §2.5.1): settings (agents, map side) start at (2, 10); once a
//! setting solves at least the pass rate of its last `window` episodes, (agents + 1, side)
//! and (agents, side + 5) join, up to (20, 40). Episodes draw a setting uniformly from the
//! open ones and an obstacle density from triangular(0, 0.33, 0.5).

use std::collections::{BTreeMap, VecDeque};

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::config::CurriculumConfig;

/// The open settings and each one's recent results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curriculum {
    config: CurriculumConfig,
    /// Open settings (agents, side) → solved flags of the last `window` episodes.
    #[serde(with = "as_pairs")]
    results: BTreeMap<(usize, u32), VecDeque<bool>>,
    /// Settings that have passed.
    passed: Vec<(usize, u32)>,
}

impl Curriculum {
    /// The curriculum at its first setting.
    pub fn new(config: CurriculumConfig) -> Self {
        let mut results = BTreeMap::new();
        results.insert(config.start, VecDeque::new());
        Self {
            config,
            results,
            passed: Vec::new(),
        }
    }

    /// Opens every setting from the start up to (`agents`, `side`) in steps of one agent and
    /// five cells (the imitation stage trains on the whole range at once).
    pub fn open_all(&mut self, agents: usize, side: u32) {
        let (a0, s0) = self.config.start;
        for a in a0..=agents.max(a0) {
            let mut s = s0;
            while s <= side.max(s0) {
                // Keep agents to at most one in eight cells, so instances can be placed.
                if a * 8 <= (s * s) as usize {
                    self.results.entry((a, s)).or_default();
                }
                s += 5;
            }
        }
    }

    /// Open settings, ascending.
    pub fn settings(&self) -> Vec<(usize, u32)> {
        self.results.keys().copied().collect()
    }

    /// A setting drawn uniformly from the open ones.
    pub fn draw(&self, rng: &mut impl rand::Rng) -> (usize, u32) {
        let keys: Vec<_> = self.results.keys().copied().collect();
        keys[rng.random_range(0..keys.len())]
    }

    /// An obstacle density from triangular(low, mode, high).
    pub fn draw_density(&self, rng: &mut impl rand::Rng) -> f64 {
        triangular(self.config.density, rng.random::<f64>())
    }

    /// Records an episode of `setting`; returns the settings opened by it.
    pub fn record(&mut self, setting: (usize, u32), solved: bool) -> Vec<(usize, u32)> {
        let window = self.config.window;
        let Some(r) = self.results.get_mut(&setting) else {
            return Vec::new();
        };
        r.push_back(solved);
        while r.len() > window {
            r.pop_front();
        }
        let rate = r.iter().filter(|&&s| s).count() as f64 / window as f64;
        if r.len() < window || rate < self.config.pass_rate || self.passed.contains(&setting) {
            return Vec::new();
        }
        self.passed.push(setting);
        let mut opened = Vec::new();
        let (a, s) = setting;
        for next in [(a + 1, s), (a, s + 5)] {
            if next.0 <= self.config.max_agents
                && next.1 <= self.config.max_size
                && !self.results.contains_key(&next)
            {
                self.results.insert(next, VecDeque::new());
                opened.push(next);
            }
        }
        // A passed setting stays open (DCC keeps training on it) unless it is dominated.
        opened
    }

    /// Stage number: settings passed so far.
    pub fn stage(&self) -> usize {
        self.passed.len()
    }

    /// Largest open agent count and map side.
    pub fn frontier(&self) -> (usize, u32) {
        let a = self.results.keys().map(|k| k.0).max().unwrap_or(0);
        let s = self.results.keys().map(|k| k.1).max().unwrap_or(0);
        (a, s)
    }

    /// Pass rate of a setting over its recorded window.
    pub fn pass_rate(&self, setting: (usize, u32)) -> Option<f64> {
        let r = self.results.get(&setting)?;
        (!r.is_empty()).then(|| r.iter().filter(|&&s| s).count() as f64 / r.len() as f64)
    }

    /// Mean pass rate over the open settings with results.
    pub fn mean_pass_rate(&self) -> f64 {
        let rates: Vec<f64> = self
            .results
            .keys()
            .filter_map(|&k| self.pass_rate(k))
            .collect();
        if rates.is_empty() {
            0.0
        } else {
            rates.iter().sum::<f64>() / rates.len() as f64
        }
    }
}

/// A map with tuple keys as a list of (key, value) pairs (JSON keys must be strings).
mod as_pairs {
    use super::*;

    type Map = BTreeMap<(usize, u32), VecDeque<bool>>;

    pub fn serialize<S: serde::Serializer>(m: &Map, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(m.iter())
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Map, D::Error> {
        let v: Vec<((usize, u32), VecDeque<bool>)> = Deserialize::deserialize(d)?;
        Ok(v.into_iter().collect())
    }
}

/// Inverse CDF of triangular(low, mode, high) at u ∈ [0, 1).
pub fn triangular((low, mode, high): (f64, f64, f64), u: f64) -> f64 {
    if high <= low {
        return low;
    }
    let f = (mode - low) / (high - low);
    if u < f {
        low + ((high - low) * (mode - low) * u).sqrt()
    } else {
        high - ((high - low) * (high - mode) * (1.0 - u)).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use panofleet_engine::rng::stream;

    #[test]
    fn passing_a_setting_opens_one_more_agent_and_five_more_cells() {
        let mut c = Curriculum::new(CurriculumConfig {
            window: 10,
            ..Default::default()
        });
        for k in 0..9 {
            assert!(c.record((2, 10), k != 3).is_empty());
        }
        // 9/10 solved reaches 0.9.
        let opened = c.record((2, 10), true);
        assert_eq!(opened, vec![(3, 10), (2, 15)]);
        assert_eq!(c.settings(), vec![(2, 10), (2, 15), (3, 10)]);
        assert_eq!(c.stage(), 1);
        assert!(c.record((2, 10), true).is_empty());
    }

    #[test]
    fn a_curriculum_round_trips_through_json() {
        let mut c = Curriculum::new(CurriculumConfig::default());
        c.record((2, 10), true);
        let text = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<Curriculum>(&text).unwrap(), c);
    }

    #[test]
    fn the_curriculum_stops_at_its_limits() {
        let mut c = Curriculum::new(CurriculumConfig {
            start: (20, 40),
            window: 1,
            ..Default::default()
        });
        assert!(c.record((20, 40), true).is_empty());
        assert_eq!(c.frontier(), (20, 40));
    }

    #[test]
    fn triangular_densities_stay_in_range_with_the_right_mean() {
        let c = Curriculum::new(CurriculumConfig::default());
        let mut rng = stream(1, "test", 0);
        let xs: Vec<f64> = (0..20_000).map(|_| c.draw_density(&mut rng)).collect();
        assert!(xs.iter().all(|&x| (0.0..=0.5).contains(&x)));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.83 / 3.0).abs() < 0.01, "{mean}");
    }
}
