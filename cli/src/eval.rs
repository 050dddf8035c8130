//! `panofleet eval <pred.ply> <gt.ply>`: accuracy, completeness, precision, recall, F-score
//! and Chamfer distance of a predicted mesh against a ground-truth mesh, as Atlas and
//! NeuralRecon evaluate (points sampled on both, down-sampled, nearest neighbours both ways);
//! prints a table and writes JSON on request.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use panofleet_engine::io::{Input, check_output_file};
use panofleet_engine::resources::Parallelism;
use panofleet_reconstruction::{ColouredMesh, EvalOptions, evaluate_meshes};

use super::CliError;

/// Arguments of `panofleet eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The predicted mesh (PLY, ASCII or binary).
    predicted: PathBuf,
    /// The ground-truth mesh (PLY).
    ground_truth: PathBuf,
    /// Distance threshold of precision, recall and F-score, metres.
    #[arg(long, default_value_t = 0.05)]
    threshold: f32,
    /// Write the metrics as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Replace an existing output file that panofleet did not write.
    #[arg(long)]
    force: bool,
    /// Threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

/// Runs `panofleet eval`.
pub fn run(args: EvalArgs, out: &mut dyn Write) -> Result<(), CliError> {
    panofleet_engine::limits::check_threads("--threads", args.threads).map_err(CliError::Usage)?;
    if let Some(json) = &args.json {
        check_output_file(
            json,
            &[
                Input::new("predicted mesh", &args.predicted),
                Input::new("ground-truth mesh", &args.ground_truth),
            ],
            args.force,
        )?;
    }
    let read = |p: &PathBuf| ColouredMesh::read_ply(p).map_err(|e| CliError::Usage(e.to_string()));
    let predicted = read(&args.predicted)?;
    let ground_truth = read(&args.ground_truth)?;
    for (what, mesh, path) in [
        ("predicted mesh", &predicted, &args.predicted),
        ("ground-truth mesh", &ground_truth, &args.ground_truth),
    ] {
        check_surface(what, mesh, path)?;
    }
    let options = EvalOptions {
        threshold: args.threshold,
        ..Default::default()
    };
    let report = evaluate_meshes(
        &predicted,
        &ground_truth,
        None,
        &options,
        &Parallelism::with_threads(args.threads),
    )
    .map_err(|e| CliError::Usage(e.to_string()))?;
    if let Some(why) = &report.invalid {
        return Err(CliError::Usage(format!(
            "{}: no result: {why}",
            args.predicted.display()
        )));
    }
    write!(out, "{}", report.to_markdown()).map_err(CliError::Output)?;
    if let Some(path) = &args.json {
        let value = serde_json::to_value(&report).expect("reports serialise");
        super::write_marked_json(path, value, "panofleet eval v1")?;
    }
    Ok(())
}

/// Refuses a mesh with no surface to sample: points are drawn on faces, so a point cloud, an
/// empty mesh or one of degenerate faces only would give a meaningless score.
fn check_surface(what: &str, mesh: &ColouredMesh, path: &std::path::Path) -> Result<(), CliError> {
    let with_area = mesh
        .triangles
        .iter()
        .filter(|t| mesh.triangle_area(t) > 0.0)
        .count();
    if with_area == 0 {
        return Err(CliError::Usage(format!(
            "{}: the {what} has no surface to evaluate ({} vertices, {} faces, none with an area); eval samples points on the faces, so give a mesh with triangles",
            path.display(),
            mesh.positions.len(),
            mesh.triangles.len()
        )));
    }
    Ok(())
}
