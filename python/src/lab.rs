//! The lab from Python: a bench sweep (`panofleet bench`'s runner, its folder and its
//! records) and a capture folder fused into a mesh (`panofleet fuse`'s library call).

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::PyBytes;

use panofleet::prelude::*;
use panofleet::reconstruction::{FuseOptions, MeshOptions, extract_mesh, fuse_sequence};
use panofleet_lab::bench::{BenchConfig, Suite, SuiteChoice, run_bench, spec};

use crate::value_error;
use crate::world::mesh_tuple;

/// Runs a benchmark sweep into `out` (resumable: a second call with the same settings runs
/// only what is missing; an `out` that is one of the suite's inputs is refused) and returns its report as JSON: planned, ran, skipped, records,
/// validation_failures, seconds, jobs, summary (one row per policy × FOV × map × agents).
/// The episodes are the lines of `out/episodes.jsonl`.
#[pyfunction]
#[pyo3(signature = (out, suite="random", policies=vec!["Pibt()".to_string()], fovs=vec![9], agents=None, instances=None, sizes=None, density=None, data=None, sets=None, maps=vec![], scens=vec![], max_steps=None, physics=false, seed=0, jobs=1, plots=false))]
#[allow(clippy::too_many_arguments)]
pub fn bench(
    py: Python<'_>,
    out: PathBuf,
    suite: &str,
    policies: Vec<String>,
    fovs: Vec<u32>,
    agents: Option<Vec<usize>>,
    instances: Option<Vec<u64>>,
    sizes: Option<Vec<u64>>,
    density: Option<f64>,
    data: Option<PathBuf>,
    sets: Option<Vec<String>>,
    maps: Vec<String>,
    scens: Vec<String>,
    max_steps: Option<u32>,
    physics: bool,
    seed: u64,
    jobs: usize,
    plots: bool,
) -> PyResult<String> {
    // The suite as `panofleet bench` chooses it: the same defaults and checks.
    let suite = Suite::choose(&SuiteChoice {
        name: Some(suite.to_string()),
        data: data.unwrap_or_else(spec::default_data_dir),
        sizes,
        density,
        sets,
        maps,
        scens,
    })
    .map_err(value_error)?;
    let mut config = BenchConfig::new(suite, out);
    config.policies = policies;
    config.fovs = fovs
        .iter()
        .map(|&f| Fov::new(f).map_err(value_error))
        .collect::<PyResult<_>>()?;
    config.agents = agents;
    config.instances = instances;
    config.max_steps = max_steps;
    config.physics = physics;
    config.seed = seed;
    panofleet::engine::limits::check_threads("jobs", jobs).map_err(value_error)?;
    config.jobs = jobs;
    config.plots = plots;
    config.progress = false;
    let report = py.detach(|| run_bench(&config)).map_err(value_error)?;
    let v = serde_json::json!({
        "planned": report.planned,
        "ran": report.ran,
        "skipped": report.skipped,
        "records": report.records,
        "validation_failures": report.validation_failures,
        "seconds": report.elapsed.as_secs_f64(),
        "jobs": report.jobs,
        "summary": report.summary,
        "plots": report.plots,
    });
    Ok(v.to_string())
}

/// Fuses a capture folder (`panofleet capture`'s output, or colour + poses for depth from
/// colour) with `options`, the RON of `FuseOptions` (e.g. `(depth: Stereo(), stride: 2,
/// volume: (voxel_size: 0.04))`); returns (report JSON, vertices, faces, colours).
#[pyfunction]
#[pyo3(signature = (folder, options=None, min_weight=0.0, threads=1))]
#[allow(clippy::type_complexity)]
pub fn fuse_folder<'py>(
    py: Python<'py>,
    folder: PathBuf,
    options: Option<&str>,
    min_weight: f32,
    threads: usize,
) -> PyResult<(
    String,
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
)> {
    let options: FuseOptions = match options {
        Some(text) => ron::from_str(text).map_err(|e| {
            value_error(format!(
                "fuse options {}: {} (the fields are volume, integration, depth, poses, seed, ignore_labels, stride, max_frames, read)",
                e.span.start, e.code
            ))
        })?,
        None => FuseOptions::default(),
    };
    if !(min_weight >= 0.0) {
        return Err(value_error("min_weight must be 0 or more"));
    }
    panofleet::engine::limits::check_threads("threads", threads).map_err(value_error)?;
    let parallelism = Parallelism::with_threads(threads);
    let (volume, report) = py
        .detach(|| fuse_sequence(&folder, &options, &parallelism, &mut |_, _| {}))
        .map_err(value_error)?;
    let mesh = py.detach(|| extract_mesh(&volume, &MeshOptions { min_weight }, &parallelism));
    let (v, f, c) = mesh_tuple(py, &mesh);
    Ok((
        serde_json::to_string(&report).expect("report serialises"),
        v,
        f,
        c,
    ))
}
