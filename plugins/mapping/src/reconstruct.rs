//! A whole reconstruction run (`panofleet reconstruct`): runs a scene with mapping on, marks
//! the ground truth each fused image could see (its true depth, so the evaluation only asks
//! for what the cameras saw, as Atlas and NeuralRecon cull their ground truth), and at the end
//! writes every map's mesh (PLY), the ground-truth mesh, the metrics (JSON and Markdown) and a
//! top-down picture per map.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;
use panofleet_capture::{CaptureOutbox, CaptureRig};
use panofleet_engine::io::{RunFolder, RunFolderError, write_atomic};
use panofleet_engine::prelude::*;
use panofleet_reconstruction::picture::{PictureStyle, top_down};
use panofleet_reconstruction::{
    DepthFrame, EvalOptions, EvalReport, MemoryUsage, MeshOptions, VisibilityCuller,
    evaluate_meshes, extract_mesh,
};
use serde::Serialize;
use serde_json::json;

use crate::{FleetMaps, MapOwner, MappingStats, ground_truth_mesh, images_of};

/// The manifest of a reconstruction folder.
pub const MANIFEST: &str = "reconstruct.json";
const FORMAT: &str = "panofleet reconstruct v1";

/// Why a reconstruction could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReconstructError {
    /// The scene does not map.
    #[error(
        "{scene}: the scene has no `mapping` entry and no cameras to map with; add cameras and `mapping: ()` (see docs/mapping.md)"
    )]
    NoMapping {
        /// The scene.
        scene: String,
    },
    /// The output folder cannot be used.
    #[error(transparent)]
    Folder(#[from] RunFolderError),
    /// A file could not be written.
    #[error("{}: cannot write: {message}; check free space and permissions", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The evaluation refused its settings.
    #[error("evaluation: {0}")]
    Eval(String),
}

/// How to reconstruct.
#[derive(Clone, Debug)]
pub struct ReconstructOptions {
    /// Output folder (created; must be empty).
    pub out: PathBuf,
    /// Meshing.
    pub mesh: MeshOptions,
    /// Evaluation.
    pub eval: EvalOptions,
    /// The picture.
    pub picture: PictureStyle,
}

impl ReconstructOptions {
    /// Defaults into `out`.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            mesh: MeshOptions::default(),
            eval: EvalOptions::default(),
            picture: PictureStyle::default(),
        }
    }
}

/// One map's result.
#[derive(Clone, Debug, Serialize)]
pub struct MapResult {
    /// Whose map.
    pub owner: MapOwner,
    /// The mesh file (relative to the output folder).
    pub mesh: String,
    /// The picture (relative to the output folder).
    pub picture: String,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Memory of the map.
    pub memory: MemoryUsage,
    /// Memory per square metre of the reconstructed surface, bytes (`None` for an empty mesh).
    pub bytes_per_square_metre: Option<f64>,
    /// The metrics against the culled ground truth.
    pub eval: EvalReport,
    /// Seconds to extract the mesh.
    pub mesh_seconds: f64,
}

/// What a reconstruction produced.
#[derive(Clone, Debug, Serialize)]
pub struct Reconstruction {
    /// Ticks run.
    pub ticks: u32,
    /// One result per map, in owner order.
    pub maps: Vec<MapResult>,
    /// Share of the ground-truth surface some fused image saw.
    pub visible_fraction: f64,
    /// What the Map stage fused.
    pub stats: MappingStats,
    /// Wall time of the whole run, seconds.
    pub seconds: f64,
}

impl Reconstruction {
    /// The results as a Markdown table.
    pub fn to_markdown(&self) -> String {
        let mut s = String::from(
            "| map | triangles | memory | accuracy | completeness | precision | recall | F-score |\n|---|---|---|---|---|---|---|---|\n",
        );
        for m in &self.maps {
            s.push_str(&format!(
                "| {} | {} | {:.1} MB | {:.2} cm | {:.2} cm | {:.4} | {:.4} | {:.4} |\n",
                m.owner.file_stem(),
                m.triangles,
                m.memory.megabytes(),
                m.eval.accuracy * 100.0,
                m.eval.completeness * 100.0,
                m.eval.precision,
                m.eval.recall,
                m.eval.fscore
            ));
        }
        s
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReconstructError> {
    write_atomic(path, |w| w.write_all(bytes)).map_err(|e| ReconstructError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Runs `sim` (built with the capture and mapping plugins, before its first tick) to the end
/// of its episode and writes the reconstruction into `options.out`; `progress(tick, max)`
/// after every tick.
pub fn reconstruct(
    sim: &mut Sim,
    scene: &Scene,
    options: &ReconstructOptions,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<Reconstruction, ReconstructError> {
    let started = Instant::now();
    let scene_name = scene
        .source
        .path
        .as_ref()
        .map_or_else(|| scene.name.clone(), |p| p.display().to_string());
    if sim.world().get_resource::<FleetMaps>().is_none() {
        return Err(ReconstructError::NoMapping { scene: scene_name });
    }
    let folder = RunFolder::new(&options.out, MANIFEST, FORMAT).not_resumable();
    // Held until the reconstruction is written: a second run into the folder is refused.
    let (_, _lock) = folder.open_locked(false, "reconstruction", |_| Ok(()))?;
    let ground_truth = ground_truth_mesh(sim.resource::<CaptureRig>());
    let mut culler = VisibilityCuller::for_mesh(&ground_truth, &options.eval);
    let parallelism = sim.resource::<Parallelism>().clone();
    let max = sim.resource::<EpisodeConfig>().max_steps;
    let mut cameras: Vec<(MapOwner, Vec3)> = Vec::new();
    let mut ticks = 0;
    while sim.tick() {
        ticks += 1;
        let fleet = sim.resource::<FleetMaps>();
        for frame in &sim.resource::<CaptureOutbox>().frames {
            if !fleet.fuses_camera(frame.camera) {
                continue;
            }
            let images = images_of(frame, fleet.images);
            if images.is_empty() {
                continue;
            }
            let owner = fleet.owner_of(frame);
            cameras.push((owner, frame.pose.centre().as_vec3()));
            for img in images {
                // What the camera saw: its true depth, moving bodies masked as when fused.
                let mask: Option<Vec<bool>> = (!fleet.ignored_labels().is_empty()).then(|| {
                    img.image
                        .labels
                        .iter()
                        .map(|l| !fleet.ignored_labels().contains(l))
                        .collect()
                });
                culler.observe(
                    &DepthFrame {
                        projection: img.projection,
                        pose: img.pose,
                        depth: &img.image.depth,
                        colour: None,
                        mask: mask.as_deref(),
                        weight: None,
                    },
                    &parallelism,
                );
            }
        }
        progress(ticks, max);
    }
    let out = &options.out;
    let gt_file = out.join("ground_truth.ply");
    write_file(&gt_file, &ground_truth.to_ply_bytes())?;
    let fleet = sim.resource::<FleetMaps>();
    let grid = sim.resource::<OccupancyGrid>().map.clone();
    let world = *sim.resource::<WorldConfig>();
    let mut maps = Vec::new();
    for (owner, volume) in &fleet.maps {
        let t0 = Instant::now();
        let mesh = extract_mesh(volume, &options.mesh, &parallelism);
        let mesh_seconds = t0.elapsed().as_secs_f64();
        let stem = owner.file_stem();
        let mesh_name = if fleet.maps.len() == 1 {
            "mesh.ply".to_string()
        } else {
            format!("mesh-{stem}.ply")
        };
        write_file(&out.join(&mesh_name), &mesh.to_ply_bytes())?;
        let eval = evaluate_meshes(
            &mesh,
            &ground_truth,
            Some(&culler),
            &options.eval,
            &parallelism,
        )
        .map_err(|e| ReconstructError::Eval(e.to_string()))?;
        let own: Vec<Vec3> = cameras
            .iter()
            .filter(|(o, _)| o == owner)
            .map(|(_, c)| *c)
            .collect();
        let picture = top_down(&mesh, &grid, &world, &own, &options.picture);
        let picture_name = format!("map-{stem}.png");
        let mut png = Vec::new();
        picture
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| ReconstructError::Write {
                path: out.join(&picture_name),
                message: e.to_string(),
            })?;
        write_file(&out.join(&picture_name), &png)?;
        let memory = volume.memory();
        maps.push(MapResult {
            owner: *owner,
            mesh: mesh_name,
            picture: picture_name,
            triangles: mesh.len(),
            bytes_per_square_metre: memory.bytes_per_square_metre(mesh.area()),
            memory,
            eval,
            mesh_seconds,
        });
    }
    let result = Reconstruction {
        ticks,
        maps,
        visible_fraction: culler.visible_fraction(),
        stats: fleet.stats.clone(),
        seconds: started.elapsed().as_secs_f64(),
    };
    write_file(
        &out.join("eval.json"),
        serde_json::to_string_pretty(&result)
            .expect("results serialise")
            .as_bytes(),
    )?;
    write_file(&out.join("eval.md"), result.to_markdown().as_bytes())?;
    folder.write(json!({
        "scene": scene_name,
        "seed": scene.seed,
        "ticks": ticks,
        "maps": result.maps.iter().map(|m| json!({"owner": m.owner, "mesh": m.mesh, "fscore": m.eval.fscore})).collect::<Vec<_>>(),
        "files": ["ground_truth.ply", "eval.json", "eval.md"],
    }))?;
    Ok(result)
}
