//! `VectorEnv`: N worlds of one scene stepped in parallel in Rust, their arrays stacked into
//! one buffer each (no per-agent Python objects). World k starts from seed `seed + k ×
//! 1_000_003` and counts on from there at every reset, so the batch is the same for any
//! thread count. A world whose episode ends is reset in the same step ("same-step"
//! autoreset): the step's observation is the new episode's first, and the finished
//! episode's return, length and success are reported for that world.

use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rayon::prelude::*;

use crate::env::{GridEnv, Layout, StepArrays};
use crate::{f32_bytes, scene_with, sim_error, value_error};

/// Seeds of world k are `seed + k × SEED_STRIDE + episode`.
const SEED_STRIDE: u64 = 1_000_003;

/// Per-world record of an episode that ended in the last step.
#[derive(Clone, Copy, Debug, Default)]
struct Finished {
    ended: bool,
    terminated: bool,
    truncated: bool,
    length: u32,
    mean_return: f32,
    success_rate: f32,
}

/// N worlds of one scene; see `panofleet.VectorEnv`.
#[pyclass(name = "VectorEnv", module = "panofleet._native")]
pub struct PyVectorEnv {
    envs: Vec<GridEnv>,
    pool: rayon::ThreadPool,
    finished: Vec<Finished>,
    seed: u64,
}

impl PyVectorEnv {
    /// One per-agent array of every world, world after world.
    fn stacked<T: Copy>(&self, pick: impl Fn(&StepArrays) -> &Vec<T>) -> Vec<T> {
        self.envs
            .iter()
            .flat_map(|e| pick(e.arrays()).iter().copied())
            .collect()
    }

    fn reset_all(&mut self, seed: Option<u64>) -> Result<(), String> {
        if let Some(s) = seed {
            self.seed = s;
        }
        let base = self.seed;
        let envs = &mut self.envs;
        self.pool.install(|| {
            envs.par_iter_mut()
                .enumerate()
                .try_for_each(|(k, e)| e.reset(Some(base.wrapping_add(k as u64 * SEED_STRIDE))))
        })?;
        self.finished = vec![Finished::default(); self.envs.len()];
        Ok(())
    }
}

#[pymethods]
impl PyVectorEnv {
    /// `VectorEnv(num_envs, path=None, text=None, observation="dcc", lifelong=False,
    /// threads=1, seed=None, max_steps=None)`.
    #[new]
    #[pyo3(signature = (num_envs, path=None, text=None, observation="dcc", lifelong=false, threads=1, seed=None, max_steps=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        path: Option<&str>,
        text: Option<&str>,
        observation: &str,
        lifelong: bool,
        threads: usize,
        seed: Option<u64>,
        max_steps: Option<u32>,
    ) -> PyResult<Self> {
        if num_envs == 0 || num_envs > 65_536 {
            return Err(value_error(format!(
                "num_envs {num_envs}: give 1 to 65536 worlds"
            )));
        }
        panofleet::engine::limits::check_threads("threads", threads).map_err(value_error)?;
        let scene = scene_with(path, text, None, max_steps)?;
        let seed = seed.unwrap_or(scene.seed);
        let layout = Layout::parse(observation).map_err(value_error)?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(value_error)?;
        let envs = py
            .detach(|| {
                pool.install(|| {
                    (0..num_envs)
                        .into_par_iter()
                        .map(|k| {
                            let mut s = scene.clone();
                            s.seed = seed.wrapping_add(k as u64 * SEED_STRIDE);
                            // Each world runs its systems on one thread: the batch is the
                            // parallel unit.
                            GridEnv::new(s, layout, lifelong, 1)
                        })
                        .collect::<Result<Vec<_>, _>>()
                })
            })
            .map_err(sim_error)?;
        Ok(Self {
            finished: vec![Finished::default(); envs.len()],
            envs,
            pool,
            seed,
        })
    }

    /// Resets every world (world k from `seed + k × 1_000_003`).
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        py.detach(|| self.reset_all(seed)).map_err(sim_error)
    }

    /// Steps every world with `actions` (num_envs × agents action bytes), resetting those
    /// whose episode ends.
    fn step(&mut self, py: Python<'_>, actions: &[u8]) -> PyResult<()> {
        let n = self.num_agents();
        if actions.len() != n * self.envs.len() {
            return Err(value_error(format!(
                "{} actions for {} worlds × {n} agents: give an array of shape ({}, {n})",
                actions.len(),
                self.envs.len(),
                self.envs.len()
            )));
        }
        let envs = &mut self.envs;
        let finished = &mut self.finished;
        let pool = &self.pool;
        py.detach(|| {
            pool.install(|| {
                envs.par_iter_mut()
                    .zip(finished.par_iter_mut())
                    .zip(actions.par_chunks(n))
                    .try_for_each(|((e, f), a)| {
                        e.step(a)?;
                        *f = Finished::default();
                        if e.episode().done {
                            let ep = e.episode();
                            let on_goal = e.arrays().on_goal.iter().filter(|g| **g == 1).count();
                            *f = Finished {
                                ended: true,
                                terminated: e.terminated(),
                                truncated: e.truncated(),
                                length: ep.tick,
                                mean_return: e.returns.iter().sum::<f32>() / n.max(1) as f32,
                                success_rate: on_goal as f32 / n.max(1) as f32,
                            };
                            // Keep the last step's rewards: the reset clears them.
                            let rewards = e.arrays().rewards.clone();
                            let collided = e.arrays().collided.clone();
                            e.reset(None)?;
                            e.set_step_outcome(rewards, collided);
                        }
                        Ok::<(), String>(())
                    })
            })
        })
        .map_err(value_error)
    }

    /// Worlds.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Agents per world.
    #[getter]
    fn num_agents(&self) -> usize {
        self.envs[0].num_agents()
    }

    /// Window side l.
    #[getter]
    fn side(&self) -> usize {
        self.envs[0].side()
    }

    /// `"dcc"` or `"pogema"`.
    #[getter]
    fn observation(&self) -> &'static str {
        match self.envs[0].layout() {
            Layout::Dcc => "dcc",
            Layout::Pogema => "pogema",
        }
    }

    /// Observations of every world, stacked (num_envs × agents × planes × l × l).
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let per = self.envs[0].arrays().observations.len();
        PyBytes::new_with(py, per * self.envs.len(), |buf| {
            for (chunk, e) in buf.chunks_exact_mut(per).zip(&self.envs) {
                chunk.copy_from_slice(&e.arrays().observations);
            }
            Ok(())
        })
        .expect("filling bytes cannot fail")
    }

    /// Rewards of the last step (num_envs × agents, float32 bytes).
    fn rewards<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        f32_bytes(py, &self.stacked(|a| &a.rewards))
    }

    /// Agents on their goals (num_envs × agents, uint8 bytes; after an autoreset, the new
    /// episode's).
    fn on_goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.stacked(|a| &a.on_goal))
    }

    /// Moves reverted in the last step (num_envs × agents, uint8 bytes).
    fn collided<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.stacked(|a| &a.collided))
    }

    /// Per world, for the episode that ended in the last step (all zero where none ended):
    /// (ended, terminated, truncated as uint8 bytes; length as uint32 bytes; mean return and
    /// success rate as float32 bytes).
    #[allow(clippy::type_complexity)]
    fn finished<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    ) {
        let f = &self.finished;
        let flags =
            |g: fn(&Finished) -> bool| -> Vec<u8> { f.iter().map(|x| g(x) as u8).collect() };
        let lengths: Vec<u32> = f.iter().map(|x| x.length).collect();
        let returns: Vec<f32> = f.iter().map(|x| x.mean_return).collect();
        let success: Vec<f32> = f.iter().map(|x| x.success_rate).collect();
        (
            PyBytes::new(py, &flags(|x| x.ended)),
            PyBytes::new(py, &flags(|x| x.terminated)),
            PyBytes::new(py, &flags(|x| x.truncated)),
            crate::u32_bytes(py, &lengths),
            f32_bytes(py, &returns),
            f32_bytes(py, &success),
        )
    }

    /// Hash of every world's state in order (determinism checks).
    fn world_hash(&mut self) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for e in &mut self.envs {
            h ^= e.sim().world_hash();
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
        h
    }
}
