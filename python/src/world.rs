//! `World`: a scene run by its own policy (PIBT, LaCAM, DCC with its shield, …) with the
//! trajectory recorded, this tick's captured frames as arrays, the fleet's TSDF maps as
//! meshes, `evaluate_mesh` scoring one mesh against another (the Atlas protocol of
//! `panofleet eval`) and `evaluate_trajectory` one camera trajectory against another (ATE and
//! RPE as `panofleet eval-traj`).

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use panofleet::capture::{CaptureOutbox, CaptureRig};
use panofleet::mapping::{FleetMaps, ground_truth_mesh};
use panofleet::prelude::*;
use panofleet::reconstruction::capture::FrameKind;
use panofleet::reconstruction::{
    ColouredMesh, EvalOptions, MeshOptions, evaluate_meshes, extract_mesh,
};
use panofleet::render::{CameraPose, RenderedImage};
use panofleet::systems::metrics::{TrajectoryLog, summarize};

use crate::{agent_cells, f32_bytes, i32_bytes, scene_with, sim_error, u32_bytes, value_error};

/// A world running its scene's policy; see `panofleet.World`.
#[pyclass(name = "World", module = "panofleet._native")]
pub struct PyWorld {
    sim: Sim,
}

fn pose_list(pose: &CameraPose) -> Vec<f64> {
    // Row-major 4 × 4 camera-to-world.
    pose.camera_to_world.transpose().to_cols_array().to_vec()
}

fn image_dict<'py>(py: Python<'py>, d: &Bound<'py, PyDict>, image: &RenderedImage) -> PyResult<()> {
    d.set_item("width", image.width)?;
    d.set_item("height", image.height)?;
    d.set_item("rgb", PyBytes::new(py, &image.rgb))?;
    d.set_item("depth", f32_bytes(py, &image.depth))?;
    d.set_item("labels", PyBytes::new(py, &image.labels))?;
    Ok(())
}

pub(crate) fn mesh_tuple<'py>(
    py: Python<'py>,
    mesh: &ColouredMesh,
) -> (
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
) {
    let v: Vec<f32> = mesh.positions.iter().flat_map(|p| p.to_array()).collect();
    let f: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let c: Vec<u8> = mesh.colours.iter().flatten().copied().collect();
    (f32_bytes(py, &v), u32_bytes(py, &f), PyBytes::new(py, &c))
}

/// A mesh from flat arrays: vertices (V × 3 float32 bytes), faces (F × 3 uint32 bytes),
/// colours (V × 3 uint8 bytes, or empty for grey).
fn mesh_of(vertices: &[u8], faces: &[u8], colours: &[u8], what: &str) -> PyResult<ColouredMesh> {
    if !vertices.len().is_multiple_of(12) || !faces.len().is_multiple_of(12) {
        return Err(value_error(format!(
            "{what}: vertices must be V × 3 float32 and faces F × 3 uint32"
        )));
    }
    let positions: Vec<glam::Vec3> = vertices
        .chunks_exact(12)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes(c[k..k + 4].try_into().expect("4 bytes"));
            glam::Vec3::new(f(0), f(4), f(8))
        })
        .collect();
    if positions.iter().any(|p| !p.is_finite()) {
        return Err(value_error(format!("{what}: a vertex is not finite")));
    }
    let n = positions.len() as u32;
    let mut triangles = Vec::with_capacity(faces.len() / 12);
    for (i, c) in faces.chunks_exact(12).enumerate() {
        let f = |k: usize| u32::from_le_bytes(c[k..k + 4].try_into().expect("4 bytes"));
        let t = [f(0), f(4), f(8)];
        if t.iter().any(|&v| v >= n) {
            return Err(value_error(format!(
                "{what}: face {i} names vertex {} of {n}",
                t.iter().max().expect("three")
            )));
        }
        triangles.push(t);
    }
    let colours: Vec<[u8; 3]> = if colours.is_empty() {
        vec![[128; 3]; positions.len()]
    } else if colours.len() == positions.len() * 3 {
        colours
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect()
    } else {
        return Err(value_error(format!(
            "{what}: colours must be V × 3 uint8 ({} vertices)",
            positions.len()
        )));
    };
    Ok(ColouredMesh {
        positions,
        colours,
        triangles,
        face_labels: Vec::new(),
    })
}

/// Scores `predicted` against `reference` (the Atlas protocol: points sampled on both,
/// accuracy, completeness, precision, recall and F-score at `threshold` metres); JSON.
#[pyfunction]
#[pyo3(signature = (vertices, faces, colours, ref_vertices, ref_faces, ref_colours, threshold=0.05, seed=0))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_mesh(
    py: Python<'_>,
    vertices: &[u8],
    faces: &[u8],
    colours: &[u8],
    ref_vertices: &[u8],
    ref_faces: &[u8],
    ref_colours: &[u8],
    threshold: f32,
    seed: u64,
) -> PyResult<String> {
    let predicted = mesh_of(vertices, faces, colours, "predicted mesh")?;
    let reference = mesh_of(ref_vertices, ref_faces, ref_colours, "reference mesh")?;
    let options = EvalOptions {
        threshold,
        seed,
        ..EvalOptions::default()
    };
    let report = py
        .detach(|| {
            evaluate_meshes(
                &predicted,
                &reference,
                None,
                &options,
                &Parallelism::serial(),
            )
        })
        .map_err(value_error)?;
    Ok(serde_json::to_string(&report).expect("report serialises"))
}

/// A trajectory given as a TUM file or as rows of `t tx ty tz qx qy qz qw` (f64 bytes, 8 a row).
fn stamped_poses(
    path: Option<String>,
    rows: Option<&[u8]>,
    what: &str,
) -> PyResult<Vec<(f64, CameraPose)>> {
    match (path, rows) {
        (Some(p), None) => panofleet::reconstruction::capture::read_tum(std::path::Path::new(&p))
            .map_err(value_error),
        (None, Some(bytes)) => {
            if bytes.len() % 64 != 0 {
                return Err(value_error(format!(
                    "the {what} is not rows of 8 float64 numbers (t tx ty tz qx qy qz qw): {} bytes",
                    bytes.len()
                )));
            }
            bytes
                .chunks_exact(64)
                .enumerate()
                .map(|(k, row)| {
                    let v: Vec<f64> = row
                        .chunks_exact(8)
                        .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
                        .collect();
                    panofleet::reconstruction::capture::tum_pose(&v)
                        .map_err(|e| value_error(format!("the {what}, row {k}: {e}")))
                })
                .collect()
        }
        _ => Err(value_error(format!(
            "give the {what} as a TUM file path or as an (N, 8) array"
        ))),
    }
}

/// Scores an estimated camera trajectory against the true one (`panofleet eval-traj`): ATE
/// after the alignment (`sim3`, `se3` or `none`), RPE over `delta` metres; JSON.
#[pyfunction]
#[pyo3(signature = (est_path, est_rows, ref_path, ref_rows, align="sim3", max_time_diff=0.01, delta=1.0))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_trajectory(
    py: Python<'_>,
    est_path: Option<String>,
    est_rows: Option<&[u8]>,
    ref_path: Option<String>,
    ref_rows: Option<&[u8]>,
    align: &str,
    max_time_diff: f64,
    delta: f64,
) -> PyResult<String> {
    use panofleet::reconstruction::{Alignment, TrajectoryOptions, evaluate_trajectory};
    let estimated = stamped_poses(est_path, est_rows, "estimated trajectory")?;
    let truth = stamped_poses(ref_path, ref_rows, "reference trajectory")?;
    let alignment = match align {
        "sim3" => Alignment::Sim3,
        "se3" => Alignment::Se3,
        "none" => Alignment::None,
        other => {
            return Err(value_error(format!(
                "align={other:?}: use \"sim3\", \"se3\" or \"none\""
            )));
        }
    };
    let options = TrajectoryOptions {
        alignment,
        max_time_diff,
        delta,
    };
    let report = py
        .detach(|| evaluate_trajectory(&estimated, &truth, &options))
        .map_err(value_error)?;
    Ok(serde_json::to_string(&report).expect("report serialises"))
}

#[pymethods]
impl PyWorld {
    /// `World(path=None, text=None, policy=None, seed=None, max_steps=None, threads=1)`.
    #[new]
    #[pyo3(signature = (path=None, text=None, policy=None, seed=None, max_steps=None, threads=1))]
    fn new(
        py: Python<'_>,
        path: Option<&str>,
        text: Option<&str>,
        policy: Option<&str>,
        seed: Option<u64>,
        max_steps: Option<u32>,
        threads: usize,
    ) -> PyResult<Self> {
        panofleet::engine::limits::check_threads("threads", threads).map_err(value_error)?;
        let mut scene = scene_with(path, text, seed, max_steps)?;
        if let Some(p) = policy {
            scene.policy =
                PolicySpec::parse(p).map_err(|e| value_error(format!("policy `{p}`: {e}")))?;
        }
        let mut sim = py
            .detach(|| {
                Sim::builder(scene)
                    .add_plugins(panofleet::DefaultPlugins)
                    .threads(threads)
                    .build()
            })
            .map_err(sim_error)?;
        sim.world_mut().insert_resource(TrajectoryLog::default());
        Ok(Self { sim })
    }

    /// Runs one tick; False (and nothing done) once the episode has ended.
    fn tick(&mut self, py: Python<'_>) -> bool {
        let sim = &mut self.sim;
        py.detach(|| sim.tick())
    }

    /// Runs up to `ticks` ticks (to the end without); returns how many ran.
    #[pyo3(signature = (ticks=None))]
    fn run(&mut self, py: Python<'_>, ticks: Option<u32>) -> u32 {
        let sim = &mut self.sim;
        py.detach(|| match ticks {
            Some(n) => sim.run(n),
            None => sim.run_to_end(),
        })
    }

    /// Whether the episode has ended.
    #[getter]
    fn done(&self) -> bool {
        self.sim.episode().done
    }

    /// Ticks run.
    #[getter]
    fn tick_count(&self) -> u32 {
        self.sim.episode().tick
    }

    /// The policy's scene name.
    #[getter]
    fn policy(&self) -> &'static str {
        self.sim.policy_name()
    }

    /// (row, col) of every agent, int32 bytes.
    fn positions<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyBytes> {
        agent_cells(py, &mut self.sim, |a| a.position)
    }

    /// (row, col) of every goal, int32 bytes.
    fn goals<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyBytes> {
        agent_cells(py, &mut self.sim, |a| a.goal)
    }

    /// (x, y metres, heading radians) of every agent's continuous pose, float32 bytes.
    fn poses<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let v: Vec<f32> = self
            .sim
            .agents()
            .iter()
            .flat_map(|a| [a.pose.position.x, a.pose.position.y, a.pose.heading])
            .collect();
        f32_bytes(py, &v)
    }

    /// Sets agent `agent`'s goal (row, col) between ticks (lifelong goals from Python).
    fn set_goal(&mut self, agent: u32, row: i32, col: i32) -> PyResult<()> {
        let map = self.sim.resource::<OccupancyGrid>().map.clone();
        let cell = Cell::new(row, col);
        if !map.contains(cell) || map.is_blocked(cell) {
            return Err(value_error(format!(
                "goal ({row}, {col}) of agent {agent}: not a free cell of the {}×{} map",
                map.height(),
                map.width()
            )));
        }
        let world = self.sim.world_mut();
        let mut q = world.query::<(&AgentId, &mut Goal)>();
        let Some((_, mut goal)) = q.iter_mut(world).find(|(id, _)| id.0 == agent) else {
            return Err(value_error(format!("no agent {agent}")));
        };
        goal.0 = cell;
        Ok(())
    }

    /// The summary as JSON (the fields of `panofleet run --json`).
    fn summary(&mut self) -> String {
        serde_json::to_string(&summarize(&mut self.sim)).expect("summary serialises")
    }

    /// The trajectory: (ticks, agents, positions int32 bytes T × n × 2, actions uint8 bytes
    /// T × n, rewards float32 bytes T × n, poses float32 bytes T × n × 3).
    #[allow(clippy::type_complexity)]
    fn trajectory<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        usize,
        usize,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    ) {
        let log = self.sim.resource::<TrajectoryLog>();
        let n = self.sim.resource::<Actions>().0.len();
        let mut pos = Vec::new();
        let mut act = Vec::new();
        let mut rew = Vec::new();
        let mut poses = Vec::new();
        for s in &log.steps {
            pos.extend(s.positions.iter().flat_map(|(r, c)| [*r, *c]));
            act.extend_from_slice(&s.actions);
            rew.extend_from_slice(&s.rewards);
            poses.extend(s.poses.iter().flat_map(|(x, y, h)| [*x, *y, *h]));
        }
        (
            log.steps.len(),
            n,
            i32_bytes(py, &pos),
            PyBytes::new(py, &act),
            f32_bytes(py, &rew),
            f32_bytes(py, &poses),
        )
    }

    /// The frames the cameras took in the last tick: dicts with camera, name, frame, tick,
    /// time_ns, agent, kind ("erp" or "pinhole"), pose (row-major 4 × 4 camera-to-world,
    /// OpenCV axes), width, height, rgb, depth (float32 bytes), labels, and for an ERP its
    /// perspective views (name, pose, fx, fy, cx, cy and the same image fields).
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let Some(outbox) = self.sim.world().get_resource::<CaptureOutbox>() else {
            return Ok(Vec::new());
        };
        let mut out = Vec::new();
        for f in &outbox.frames {
            let d = PyDict::new(py);
            d.set_item("camera", f.camera)?;
            d.set_item("name", &f.camera_name)?;
            d.set_item("frame", f.frame)?;
            d.set_item("tick", f.tick)?;
            d.set_item("time_ns", f.time_ns)?;
            d.set_item("agent", f.agent)?;
            d.set_item(
                "kind",
                match f.kind {
                    FrameKind::Erp { .. } => "erp",
                    _ => "pinhole",
                },
            )?;
            d.set_item("pose", pose_list(&f.pose))?;
            if let Some(image) = &f.image {
                image_dict(py, &d, image)?;
            }
            let mut views = Vec::new();
            for v in &f.views {
                let vd = PyDict::new(py);
                vd.set_item("name", &v.name)?;
                vd.set_item("pose", pose_list(&v.pose))?;
                vd.set_item("fx", v.intrinsics.fx)?;
                vd.set_item("fy", v.intrinsics.fy)?;
                vd.set_item("cx", v.intrinsics.cx)?;
                vd.set_item("cy", v.intrinsics.cy)?;
                if let Some(image) = &v.image {
                    image_dict(py, &vd, image)?;
                }
                views.push(vd);
            }
            d.set_item("views", views)?;
            out.push(d);
        }
        Ok(out)
    }

    /// The owners of the fleet's TSDF maps ("fleet", "agent3", "camera1", …; empty without
    /// a `mapping` section).
    fn map_owners(&self) -> Vec<String> {
        self.sim
            .world()
            .get_resource::<FleetMaps>()
            .map(|m| m.maps.keys().map(|o| o.file_stem()).collect())
            .unwrap_or_default()
    }

    /// The mesh of one map (marching cubes over what was fused so far): (vertices float32
    /// bytes V × 3, faces uint32 bytes F × 3, colours uint8 bytes V × 3).
    #[pyo3(signature = (owner=None, min_weight=0.0))]
    #[allow(clippy::type_complexity)]
    fn mesh<'py>(
        &self,
        py: Python<'py>,
        owner: Option<&str>,
        min_weight: f32,
    ) -> PyResult<(
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    )> {
        let Some(maps) = self.sim.world().get_resource::<FleetMaps>() else {
            return Err(value_error(
                "this scene maps nothing: add a `mapping` section (docs/mapping.md)",
            ));
        };
        let owners: Vec<String> = maps.maps.keys().map(|o| o.file_stem()).collect();
        let volume = match owner {
            None => maps.maps.values().next(),
            Some(name) => maps
                .maps
                .iter()
                .find(|(o, _)| o.file_stem() == name)
                .map(|(_, v)| v),
        };
        let Some(volume) = volume else {
            return Err(value_error(format!(
                "no map `{}`: the maps are {}",
                owner.unwrap_or(""),
                owners.join(", ")
            )));
        };
        if !(min_weight >= 0.0) {
            return Err(value_error("min_weight must be 0 or more"));
        }
        let options = MeshOptions { min_weight };
        let parallelism = self.sim.resource::<Parallelism>().clone();
        let mesh = py.detach(|| extract_mesh(volume, &options, &parallelism));
        Ok(mesh_tuple(py, &mesh))
    }

    /// The scene's true surface as a mesh (needs a `cameras` section): the same arrays as
    /// `mesh`.
    #[allow(clippy::type_complexity)]
    fn ground_truth_mesh<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
        Bound<'py, PyBytes>,
    )> {
        let Some(rig) = self.sim.world().get_resource::<CaptureRig>() else {
            return Err(value_error(
                "the ground-truth mesh is built from the capture rig: the scene needs a `cameras` section",
            ));
        };
        Ok(mesh_tuple(py, &ground_truth_mesh(rig)))
    }

    /// 64-bit hash of the world.
    fn world_hash(&mut self) -> u64 {
        self.sim.world_hash()
    }
}
