//! `panofleet._native`: the Rust side of the `panofleet` Python package (python/panofleet is
//! the Python side, which turns the flat buffers handed out here into NumPy arrays and wraps
//! them in the PettingZoo and Gymnasium APIs).
//!
//! | class or function | what it is |
//! |---|---|
//! | `GridEnv` | one scene's world stepped by Python ([`env::GridEnv`]) |
//! | `VectorEnv` | N worlds stepped in parallel, arrays stacked ([`vector`]) |
//! | `World` | any scene run by its own policy: ticks, trajectory, summary, captured frames, meshes ([`world`]) |
//! | `load_scene`, `evaluate_mesh`, `evaluate_trajectory` | a scene checked and described; a mesh scored against another; a camera trajectory against another |
//! | `bench`, `fuse_folder` | a benchmark sweep; a capture folder fused into a mesh ([`lab`]) |
//!
//! Errors of the engine become `panofleet.SceneError` (bad scenes, with file:line:column and
//! the fix) or `ValueError` (bad arguments); a panic becomes a Python exception, never an
//! abort.

mod env;
mod lab;
mod vector;
mod world;

use pyo3::create_exception;
use pyo3::exceptions::{PyKeyError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyString};

use panofleet::prelude::*;

create_exception!(
    _native,
    SceneError,
    PyValueError,
    "A scene file or scene text the engine refuses; the message names the file, line:column, the field and the fix."
);

/// A scene from a file path or from RON text (`path` then names it in errors).
fn scene_of(path: Option<&str>, text: Option<&str>) -> PyResult<Scene> {
    let scene = match (path, text) {
        (Some(p), None) => Scene::load(std::path::Path::new(p)),
        (p, Some(t)) => Scene::from_ron(t, p.map(std::path::PathBuf::from)),
        (None, None) => {
            return Err(PyValueError::new_err(
                "give a scene: a file path or RON text (text=...)",
            ));
        }
    };
    scene.map_err(|e| SceneError::new_err(e.to_string()))
}

/// A scene with the caller's overrides of its seed and tick budget (checked again).
fn scene_with(
    path: Option<&str>,
    text: Option<&str>,
    seed: Option<u64>,
    max_steps: Option<u32>,
) -> PyResult<Scene> {
    let mut scene = scene_of(path, text)?;
    if let Some(s) = seed {
        scene.seed = s;
    }
    if let Some(m) = max_steps {
        scene.max_steps = m;
        scene.validate_settings().map_err(sim_error)?;
    }
    Ok(scene)
}

/// An engine error on building or running a world.
fn sim_error(e: impl std::fmt::Display) -> PyErr {
    SceneError::new_err(e.to_string())
}

/// A bad argument.
fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// `v` as little-endian bytes, written straight into a Python `bytes`.
fn le_bytes<'py, T: Copy, const N: usize>(
    py: Python<'py>,
    v: &[T],
    to_le: fn(T) -> [u8; N],
) -> Bound<'py, PyBytes> {
    PyBytes::new_with(py, v.len() * N, |buf| {
        for (chunk, x) in buf.chunks_exact_mut(N).zip(v) {
            chunk.copy_from_slice(&to_le(*x));
        }
        Ok(())
    })
    .expect("filling bytes cannot fail")
}

fn f32_bytes<'py>(py: Python<'py>, v: &[f32]) -> Bound<'py, PyBytes> {
    le_bytes(py, v, f32::to_le_bytes)
}

fn u32_bytes<'py>(py: Python<'py>, v: &[u32]) -> Bound<'py, PyBytes> {
    le_bytes(py, v, u32::to_le_bytes)
}

fn i32_bytes<'py>(py: Python<'py>, v: &[i32]) -> Bound<'py, PyBytes> {
    le_bytes(py, v, i32::to_le_bytes)
}

/// One cell of every agent (its position or its goal) as (row, col) int32 bytes.
fn agent_cells<'py>(
    py: Python<'py>,
    sim: &mut Sim,
    cell: fn(&panofleet::engine::sim::AgentSnapshot) -> Cell,
) -> Bound<'py, PyBytes> {
    let v: Vec<i32> = sim
        .agents()
        .iter()
        .flat_map(|a| {
            let c = cell(a);
            [c.row, c.col]
        })
        .collect();
    i32_bytes(py, &v)
}

/// Checks a scene and describes it as JSON: name, seed, map size, agents with starts and
/// goals, field of view, policy, max_steps, and which plugin sections it has.
#[pyfunction]
#[pyo3(signature = (path=None, text=None))]
fn load_scene(path: Option<&str>, text: Option<&str>) -> PyResult<String> {
    let scene = scene_of(path, text)?;
    let instance = scene.instance().map_err(sim_error)?;
    let cells = |v: &[Cell]| v.iter().map(|c| (c.row, c.col)).collect::<Vec<_>>();
    let v = serde_json::json!({
        "name": scene.name,
        "seed": scene.seed,
        "height": instance.map.height(),
        "width": instance.map.width(),
        "map": instance.map.to_ascii(),
        "starts": cells(&instance.agents.starts),
        "goals": cells(&instance.agents.goals),
        "fov": scene.fov.side(),
        "policy": scene.policy.ron,
        "max_steps": scene.max_steps,
        "cameras": scene.cameras.is_some(),
        "imus": scene.imus.is_some(),
        "mapping": scene.mapping.is_some(),
        "mission": scene.mission.is_some(),
    });
    Ok(v.to_string())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(load_scene, m)?)?;
    m.add_function(wrap_pyfunction!(world::evaluate_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(world::evaluate_trajectory, m)?)?;
    m.add_function(wrap_pyfunction!(lab::bench, m)?)?;
    m.add_function(wrap_pyfunction!(lab::fuse_folder, m)?)?;
    m.add_class::<PyGridEnv>()?;
    m.add_class::<vector::PyVectorEnv>()?;
    m.add_class::<world::PyWorld>()?;
    Ok(())
}

/// One world stepped by Python: see `panofleet.ParallelEnv` for the API built on it.
#[pyclass(name = "GridEnv", module = "panofleet._native")]
pub struct PyGridEnv {
    inner: env::GridEnv,
    /// PettingZoo's agent names (`agent_0` …), made once, and their indexes.
    names: Vec<Py<PyString>>,
    index: std::collections::HashMap<String, usize>,
}

#[pymethods]
impl PyGridEnv {
    /// `GridEnv(path=None, text=None, observation="dcc", lifelong=False, threads=1,
    /// seed=None, max_steps=None)`.
    #[new]
    #[pyo3(signature = (path=None, text=None, observation="dcc", lifelong=false, threads=1, seed=None, max_steps=None))]
    fn new(
        path: Option<&str>,
        text: Option<&str>,
        observation: &str,
        lifelong: bool,
        threads: usize,
        seed: Option<u64>,
        max_steps: Option<u32>,
    ) -> PyResult<Self> {
        let scene = scene_with(path, text, seed, max_steps)?;
        let layout = env::Layout::parse(observation).map_err(value_error)?;
        let inner = env::GridEnv::new(scene, layout, lifelong, threads).map_err(sim_error)?;
        let n = inner.num_agents();
        let names = Python::attach(|py| {
            (0..n)
                .map(|i| PyString::new(py, &format!("agent_{i}")).unbind())
                .collect()
        });
        let index = (0..n).map(|i| (format!("agent_{i}"), i)).collect();
        Ok(Self {
            inner,
            names,
            index,
        })
    }

    /// Starts an episode (see `GridEnv::reset` in Rust for the seed rule).
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        let inner = &mut self.inner;
        py.detach(|| inner.reset(seed)).map_err(sim_error)
    }

    /// Plays one joint action given as bytes (one action index per agent).
    fn step(&mut self, py: Python<'_>, actions: &[u8]) -> PyResult<()> {
        let inner = &mut self.inner;
        py.detach(|| inner.step(actions)).map_err(value_error)
    }

    /// PettingZoo's step in one call: `actions` maps agent names to action indices (agents
    /// left out stay); returns the rewards, terminations, truncations and infos dicts by agent
    /// name (the observations are read with `observations()`).
    #[allow(clippy::type_complexity)]
    fn step_agents<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyDict>,
    ) -> PyResult<(
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
    )> {
        let n = self.names.len();
        let mut joint = vec![4u8; n];
        for (k, v) in actions.iter() {
            let name = k.str()?;
            let name = name.to_cow()?;
            let name: &str = &name;
            let Some(&i) = self.index.get(name) else {
                return Err(PyKeyError::new_err(format!(
                    "no agent {name:?}: the agents are agent_0 … agent_{}",
                    n.saturating_sub(1)
                )));
            };
            let a: i64 = v.extract().map_err(|_| {
                PyValueError::new_err(format!(
                    "the action of {name} is not a whole number: actions are 0 up, 1 down, 2 left, 3 right, 4 stay"
                ))
            })?;
            if !(0..=4).contains(&a) {
                return Err(PyValueError::new_err(format!(
                    "action {a} of {name}: actions are 0 up, 1 down, 2 left, 3 right, 4 stay"
                )));
            }
            joint[i] = a as u8;
        }
        let inner = &mut self.inner;
        py.detach(|| inner.step(&joint)).map_err(value_error)?;
        let arrays = self.inner.arrays();
        let (term, trunc) = (self.inner.terminated(), self.inner.truncated());
        let rewards = PyDict::new(py);
        let terminations = PyDict::new(py);
        let truncations = PyDict::new(py);
        let infos = PyDict::new(py);
        let (k_goal, k_col, k_reached) = (
            pyo3::intern!(py, "on_goal"),
            pyo3::intern!(py, "collided"),
            pyo3::intern!(py, "reached"),
        );
        for (i, name) in self.names.iter().enumerate() {
            let name = name.bind(py);
            rewards.set_item(name, arrays.rewards[i])?;
            terminations.set_item(name, term)?;
            truncations.set_item(name, trunc)?;
            let info = PyDict::new(py);
            info.set_item(k_goal, arrays.on_goal[i] == 1)?;
            info.set_item(k_col, arrays.collided[i] == 1)?;
            info.set_item(k_reached, arrays.reached[i])?;
            infos.set_item(name, info)?;
        }
        Ok((rewards, terminations, truncations, infos))
    }

    /// Agents.
    #[getter]
    fn num_agents(&self) -> usize {
        self.inner.num_agents()
    }

    /// Window side l.
    #[getter]
    fn side(&self) -> usize {
        self.inner.side()
    }

    /// `"dcc"` or `"pogema"`.
    #[getter]
    fn observation(&self) -> &'static str {
        match self.inner.layout() {
            env::Layout::Dcc => "dcc",
            env::Layout::Pogema => "pogema",
        }
    }

    /// Observations as bytes (agents × planes × l × l; uint8 or float32).
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.arrays().observations)
    }

    /// Rewards of the last step, float32 bytes.
    fn rewards<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        f32_bytes(py, &self.inner.arrays().rewards)
    }

    /// Episode returns so far, float32 bytes.
    fn returns<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        f32_bytes(py, &self.inner.returns)
    }

    /// Moves the grid rules reverted in the last step, uint8 bytes.
    fn collided<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.arrays().collided)
    }

    /// Agents on their goals, uint8 bytes.
    fn on_goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.arrays().on_goal)
    }

    /// Goals reached in the last step, uint8 bytes.
    fn reached<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.arrays().reached)
    }

    /// (row, col) of every agent, int32 bytes (agents × 2).
    fn positions<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyBytes> {
        agent_cells(py, self.inner.sim(), |a| a.position)
    }

    /// (row, col) of every goal, int32 bytes (agents × 2).
    fn goals<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyBytes> {
        agent_cells(py, self.inner.sim(), |a| a.goal)
    }

    /// (height, width, blocked u8 bytes, agent id + 1 per cell u32 bytes, goals per cell u32
    /// bytes).
    fn state<'py>(
        &mut self,
        py: Python<'py>,
    ) -> (
        usize,
        usize,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    ) {
        let (h, w, blocked, agents, goals) = self.inner.state();
        (
            h,
            w,
            PyBytes::new(py, &blocked),
            u32_bytes(py, &agents),
            u32_bytes(py, &goals),
        )
    }

    /// Ticks run in this episode.
    #[getter]
    fn tick(&self) -> u32 {
        self.inner.episode().tick
    }

    /// The tick budget.
    #[getter]
    fn max_steps(&self) -> u32 {
        self.inner.sim_ref().resource::<EpisodeConfig>().max_steps
    }

    /// Whether the episode ended solved (every agent on its goal at once).
    #[getter]
    fn terminated(&self) -> bool {
        self.inner.terminated()
    }

    /// Whether the episode ran out of ticks unsolved.
    #[getter]
    fn truncated(&self) -> bool {
        self.inner.truncated()
    }

    /// Whether goals are handed out anew on arrival.
    #[getter]
    fn lifelong(&self) -> bool {
        self.inner.lifelong()
    }

    /// The episode's summary as JSON (the same fields as `panofleet run --json`).
    fn summary(&mut self) -> String {
        let s = panofleet::systems::metrics::summarize(self.inner.sim());
        serde_json::to_string(&s).expect("summary serialises")
    }

    /// A top-down picture of the grid, agents, goals and windows: (height, width, RGB bytes),
    /// about `target_px` pixels on the long side.
    #[pyo3(signature = (target_px=640))]
    fn render_rgb<'py>(
        &mut self,
        py: Python<'py>,
        target_px: u32,
    ) -> (u32, u32, Bound<'py, PyBytes>) {
        let sim = self.inner.sim();
        let map = sim.resource::<OccupancyGrid>().map.clone();
        let agents = sim.agents();
        let positions: Vec<Cell> = agents.iter().map(|a| a.position).collect();
        let goals: Vec<Cell> = agents.iter().map(|a| a.goal).collect();
        let fov = sim.resource::<ObservationConfig>().fov;
        let style = panofleet::render::topdown::TopdownStyle::fit(&map, target_px.clamp(16, 4096));
        let img = panofleet::render::topdown::draw(&map, &positions, &goals, fov, style);
        (img.height(), img.width(), PyBytes::new(py, img.as_raw()))
    }

    /// The map as ASCII rows (`.` free, `@` blocked).
    fn map_rows(&self) -> Vec<String> {
        self.inner
            .sim_ref()
            .resource::<OccupancyGrid>()
            .map
            .to_ascii()
    }

    /// 64-bit hash of the world (equal hashes: bit-identical runs).
    fn world_hash(&mut self) -> u64 {
        self.inner.sim().world_hash()
    }
}
