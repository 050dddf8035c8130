//! The fleet study (`panofleet explore`): one building explored by fleets of several sizes,
//! with several exploration planners and MAPF policies; per run the coverage curve, the time
//! to 90% and 95% coverage, F-score@5 cm, metres driven, collisions (checked by the validator),
//! goal reassignments and bytes sent; across runs the speed-up against one robot and the
//! efficiency; a document with plots (docs/fleet-study.md). Results go to `results.jsonl`, one
//! line per finished run, so a rerun resumes where the last one stopped.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::time::Instant;

use panofleet_capture::{CaptureOutbox, CaptureRig};
use panofleet_engine::io::{
    JsonLinesAppender, RunFolder, RunFolderError, fingerprint, read_json_lines, same_fingerprint,
    write_atomic,
};
use panofleet_engine::prelude::*;
use panofleet_engine::scene::{AgentSpec, AgentsSpec};
use panofleet_engine::sync::floor_plan;
use panofleet_explore::Exploration;
use panofleet_explore::picture::exploration_frame;
use panofleet_explore::spec::{ExplorePlanner, MissionSpec, mission_spec};
use panofleet_mapping::{FleetMaps, MapOwner, ground_truth_mesh};
use panofleet_reconstruction::evaluation::{NearestNeighbours, mesh_points};
use panofleet_reconstruction::{EvalOptions, MeshOptions, Sampling, extract_mesh};
use panofleet_render::topdown;
use panofleet_systems::metrics::validation::{GoalRule, validate_episode};
use panofleet_systems::metrics::{TrajectoryLog, summarize};
use serde::{Deserialize, Serialize};
use serde_json::json;

mod report;

use report::write_report;

/// The manifest of a fleet-study folder.
pub const MANIFEST: &str = "explore.json";
const FORMAT: &str = "panofleet explore v1";
/// The most robots one run may have.
pub const MAX_ROBOTS: usize = 256;

/// Why the study could not run.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// The scene or a plugin refused.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The scene is not an exploration.
    #[error("{scene}: {message}; {fix}")]
    Scene {
        /// The scene file.
        scene: String,
        /// What is wrong.
        message: String,
        /// How to fix it.
        fix: String,
    },
    /// The output folder cannot be used.
    #[error(transparent)]
    Folder(#[from] RunFolderError),
    /// A file could not be read or written.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

fn file_error(path: &Path) -> impl Fn(String) -> FleetError + '_ {
    move |message| FleetError::File {
        path: path.to_path_buf(),
        message,
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct FleetOptions {
    /// The exploration scene.
    pub scene: PathBuf,
    /// The study folder (results.jsonl, one folder per run with its mesh).
    pub out: PathBuf,
    /// The document to write (its plots go into the folder of the same name), if any.
    pub doc: Option<PathBuf>,
    /// Fleet sizes.
    pub robots: Vec<usize>,
    /// Exploration planners (`None`: the scene's).
    pub planners: Vec<ExplorePlanner>,
    /// MAPF policies, as in scenes (`None`: the scene's).
    pub policies: Vec<PolicySpec>,
    /// Tick budget instead of the scene's.
    pub max_steps: Option<u32>,
    /// Threads (results do not depend on it).
    pub threads: usize,
    /// An animated GIF of the (single) run.
    pub render: Option<PathBuf>,
    /// Write each run's final mesh (PLY).
    pub meshes: bool,
}

/// One finished run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FleetRun {
    /// Exploration planner.
    pub planner: String,
    /// MAPF policy, as written in scenes.
    pub policy: String,
    /// Robots.
    pub robots: usize,
    /// Ticks run.
    pub ticks: u32,
    /// Seconds of simulated time per tick.
    pub tick_seconds: f64,
    /// Whether the coverage target ended the run (rather than the tick budget).
    pub reached_target: bool,
    /// The final surface coverage (share of the visible ground-truth surface within 5 cm of
    /// the map).
    pub coverage: f64,
    /// Share of the sampled surface visible from some free cell.
    pub visible_share: f64,
    /// First tick with 90% coverage.
    pub time_to_90: Option<u32>,
    /// First tick with 95% coverage.
    pub time_to_95: Option<u32>,
    /// Metres driven by the whole fleet.
    pub metres: f64,
    /// Share of the final mesh within 5 cm of the ground truth.
    pub precision: f64,
    /// Share of the visible ground-truth surface within 5 cm of the final mesh.
    pub recall: f64,
    /// F-score@5 cm: the harmonic mean of the precision and the recall.
    pub fscore: f64,
    /// Contacts between bodies (none allowed).
    pub physical_collisions: u64,
    /// Grid moves the step rules reverted.
    pub grid_collisions: u64,
    /// What the validator found wrong with the trajectory (`None`: nothing).
    pub validator: Option<String>,
    /// Goals the planner gave.
    pub goals_given: u64,
    /// Goals reached.
    pub goals_reached: u64,
    /// Goals replaced before they were reached.
    pub reassignments: u64,
    /// Images fused into the shared map.
    pub images: u64,
    /// Bytes of the images sent to the shared map.
    pub image_bytes: u64,
    /// Bytes of the map updates (changed blocks) the fusion produced.
    pub update_bytes: u64,
    /// Wall time of the run, seconds (not deterministic).
    pub seconds: f64,
    /// Of which building the world (with the coverage target's renders), seconds.
    pub build_seconds: f64,
    /// Of which the ticks, seconds.
    pub loop_seconds: f64,
    /// Of which meshing and evaluating the final map, seconds.
    pub evaluation_seconds: f64,
    /// Of the ticks, rendering the cameras' frames, seconds.
    pub capture_seconds: f64,
    /// Of the ticks, fusing the frames into the map, seconds.
    pub mapping_seconds: f64,
    /// Of the ticks, the exploration planner and the coverage measurements, seconds.
    pub explore_seconds: f64,
    /// (tick, coverage, metres) at each measurement.
    pub curve: Vec<(u32, f64, f64)>,
    /// The final mesh (relative to the study folder), if written.
    pub mesh: Option<String>,
}

impl FleetRun {
    fn key(&self) -> (String, String, usize) {
        (self.planner.clone(), self.policy.clone(), self.robots)
    }

    /// Goals reached per tick.
    pub fn throughput(&self) -> f64 {
        self.goals_reached as f64 / self.ticks.max(1) as f64
    }

    /// Ticks per second of wall time (the ticks alone).
    pub fn ticks_per_second(&self) -> f64 {
        self.ticks as f64 / self.loop_seconds.max(1e-9)
    }
}

/// The exploration scene with `robots` robots on the free cells nearest its dock, and the
/// given planner and policy.
pub fn fleet_scene(
    base: &Scene,
    robots: usize,
    planner: ExplorePlanner,
    policy: &PolicySpec,
) -> Result<Scene, FleetError> {
    let scene_name = base
        .source
        .path
        .as_ref()
        .map_or_else(|| base.name.clone(), |p| p.display().to_string());
    let refuse = |message: String, fix: &str| FleetError::Scene {
        scene: scene_name.clone(),
        message,
        fix: fix.into(),
    };
    let Some(MissionSpec::Explore(spec)) = mission_spec(base).map_err(SimError::from)? else {
        return Err(refuse(
            "the scene has no exploration mission".into(),
            "add `mission: Explore(planner: Frontier)` and `mapping: ()` (see docs/fleet.md)",
        ));
    };
    if robots == 0 || robots > MAX_ROBOTS {
        return Err(refuse(
            format!("{robots} robots: use 1 to {MAX_ROBOTS}"),
            "pick smaller fleets with --robots",
        ));
    }
    let instance = base.instance().map_err(SimError::from)?;
    let plan = floor_plan(base, &instance);
    let dock = match spec.dock {
        Some((r, c)) => Cell::new(r, c),
        None => instance.agents.starts[0],
    };
    if !plan.contains(dock) || plan.is_blocked(dock) {
        return Err(refuse(
            format!("the dock ({}, {}) is not a free cell", dock.row, dock.col),
            "set `mission: Explore(dock: (row, col))` to a free cell",
        ));
    }
    // Breadth-first from the dock: the robots stand on the nearest free cells.
    let mut seen = vec![false; plan.len()];
    let mut queue = VecDeque::from([dock]);
    seen[plan.index(dock)] = true;
    let mut cells = Vec::new();
    while let Some(c) = queue.pop_front() {
        cells.push(c);
        if cells.len() == robots {
            break;
        }
        for a in [Action::Up, Action::Down, Action::Left, Action::Right] {
            let n = c.step(a);
            if plan.contains(n) && !plan.is_blocked(n) && !seen[plan.index(n)] {
                seen[plan.index(n)] = true;
                queue.push_back(n);
            }
        }
    }
    if cells.len() < robots {
        return Err(refuse(
            format!(
                "only {} free cells are reachable from the dock, {robots} robots asked",
                cells.len()
            ),
            "use fewer robots",
        ));
    }
    let mut scene = base.clone();
    scene.agents = Some(AgentsSpec::Explicit(
        cells
            .iter()
            .map(|c| AgentSpec {
                start: (c.row, c.col),
                goal: (c.row, c.col),
            })
            .collect(),
    ));
    scene.policy = policy.clone();
    let mut spec = spec.clone();
    spec.planner = planner;
    spec.dock = Some((dock.row, dock.col));
    scene.mission = Some(MissionSpec::Explore(spec).to_section());
    Ok(scene)
}

/// Runs one exploration to its end; writes the mesh into `mesh_path` and a GIF into
/// `render` when given.
pub fn run_one(
    scene: Scene,
    threads: usize,
    mesh_path: Option<&Path>,
    render: Option<&Path>,
    progress: &mut dyn FnMut(u32, u32, f64),
) -> Result<FleetRun, FleetError> {
    let started = Instant::now();
    let planner = match mission_spec(&scene).map_err(SimError::from)? {
        Some(MissionSpec::Explore(s)) => s.planner,
        None => ExplorePlanner::Frontier,
    };
    let policy = scene.policy.ron.clone();
    let tick_seconds = scene.tick_seconds;
    let fov = scene.fov;
    let mut sim = Sim::builder(scene)
        .add_plugins(panofleet::DefaultPlugins)
        .threads(threads)
        .build()?;
    sim.world_mut().insert_resource(TrajectoryLog::default());
    let build_seconds = started.elapsed().as_secs_f64();
    let starts: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
    let max = sim.resource::<EpisodeConfig>().max_steps;
    let map = sim.resource::<OccupancyGrid>().map.clone();
    let style = topdown::TopdownStyle::fit(&map, 640);
    let mut frames = Vec::new();
    let mut ticks = 0;
    while sim.tick() {
        ticks += 1;
        let coverage = sim.resource::<Exploration>().coverage();
        if render.is_some() && (ticks % 2 == 0 || sim.episode().done) {
            let agents = sim.agents();
            let pos: Vec<Cell> = agents.iter().map(|a| a.position).collect();
            let goals: Vec<Cell> = agents.iter().map(|a| a.goal).collect();
            frames.push(exploration_frame(
                &map,
                sim.resource::<Exploration>(),
                &pos,
                &goals,
                fov,
                style,
            ));
        }
        progress(ticks, max, coverage);
    }
    let loop_seconds = started.elapsed().as_secs_f64() - build_seconds;
    let evaluation_started = Instant::now();
    let summary = summarize(&mut sim);
    let validator = validate_episode(&sim, &starts, GoalRule::NotRequired)
        .err()
        .map(|e| e.to_string());
    let goals_reached = sim
        .agents()
        .iter()
        .map(|a| a.stats.goals_reached as u64)
        .sum();
    let parallelism = sim.resource::<Parallelism>().clone();
    let ground_truth = ground_truth_mesh(sim.resource::<CaptureRig>());
    let fleet = sim.resource::<FleetMaps>();
    let volume = fleet
        .map(MapOwner::Fleet)
        .ok_or_else(|| FleetError::Scene {
            scene: "the exploration".into(),
            message: "the fleet has no shared map".into(),
            fix: "use `mapping: (maps: Shared)`".into(),
        })?;
    let mesh = extract_mesh(volume, &MeshOptions::default(), &parallelism);
    // Precision needs no culling (every mesh point is asked to lie near the truth); recall is
    // measured on the visible surface (the coverage target's points) against points sampled
    // on the mesh, as the evaluation samples them.
    let (precision, recall) = if mesh.is_empty() {
        (0.0, 0.0)
    } else {
        // The mesh is sampled at 2 cm spacing (the evaluation's down-sampling voxel) rather
        // than 1 cm: the same points after down-sampling, a quarter of the work on a floor.
        let eval = EvalOptions {
            sampling: Sampling::Uniform { density: 2500.0 },
            ..EvalOptions::default()
        };
        // One direction each: precision from the mesh's points to the truth's, recall from
        // the visible truth to the mesh's (the two directions of `evaluate_meshes` would also
        // measure the whole truth against the mesh, which nothing here reads: most of the
        // evaluation's time).
        let predicted = mesh_points(&mesh, &eval);
        let truth = mesh_points(&ground_truth, &eval);
        let precision =
            NearestNeighbours::new(&truth).share_within(&predicted, eval.threshold, &parallelism);
        let target = &sim.resource::<Exploration>().target;
        let recall = NearestNeighbours::new(&predicted).share_within(
            &target.points,
            eval.threshold,
            &parallelism,
        );
        (precision, recall)
    };
    if let Some(path) = mesh_path {
        write_atomic(path, |w| w.write_all(&mesh.to_ply_bytes()))
            .map_err(|e| file_error(path)(format!("cannot write: {e}")))?;
    }
    if let Some(path) = render {
        write_atomic(path, |w| {
            topdown::encode_gif(&frames, 80, w).map_err(std::io::Error::other)
        })
        .map_err(|e| file_error(path)(format!("cannot write: {e}")))?;
    }
    let stats = fleet.stats.clone();
    let capture_seconds = sim.resource::<CaptureOutbox>().seconds;
    let ex = sim.resource::<Exploration>();
    let coverage = ex.coverage();
    let fscore = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    Ok(FleetRun {
        planner: planner.name().to_string(),
        policy,
        robots: starts.len(),
        ticks,
        tick_seconds,
        reached_target: sim.episode().target_reached,
        coverage,
        visible_share: ex.target.visible_share,
        time_to_90: ex.time_to(0.9),
        time_to_95: ex.time_to(0.95),
        metres: ex.history.last().map_or(0.0, |s| s.metres),
        precision,
        recall,
        fscore,
        physical_collisions: summary.physical_collisions,
        grid_collisions: summary.grid_collisions,
        validator,
        goals_given: ex.goals_given,
        goals_reached,
        reassignments: ex.reassignments,
        images: stats.images,
        image_bytes: stats.image_bytes,
        update_bytes: stats.update_bytes,
        seconds: started.elapsed().as_secs_f64(),
        build_seconds,
        loop_seconds,
        evaluation_seconds: evaluation_started.elapsed().as_secs_f64(),
        capture_seconds,
        mapping_seconds: stats.seconds,
        explore_seconds: ex.seconds,
        curve: ex
            .history
            .iter()
            .map(|s| (s.tick, s.coverage, s.metres))
            .collect(),
        mesh: None,
    })
}

fn read_results(path: &Path) -> Result<Vec<FleetRun>, FleetError> {
    // A torn last line (an interrupted append) is cut, and its run is done again.
    let lines = read_json_lines(
        path,
        true,
        "a fleet-study run",
        "delete the line to run it again",
    )
    .map_err(|e| file_error(path)(e.to_string()))?;
    Ok(lines.records.into_iter().map(|(_, r)| r).collect())
}

/// Runs (or resumes) the study; `progress` hears one line per step. Returns every run's
/// result (those of earlier invocations included), in run order.
pub fn run_study(
    options: &FleetOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<FleetRun>, FleetError> {
    let text =
        std::fs::read(&options.scene).map_err(|e| file_error(&options.scene)(e.to_string()))?;
    let mut base = Scene::load(&options.scene).map_err(SimError::from)?;
    if let Some(m) = options.max_steps {
        base.max_steps = m;
    }
    let Some(MissionSpec::Explore(spec)) = mission_spec(&base).map_err(SimError::from)? else {
        return Err(FleetError::Scene {
            scene: options.scene.display().to_string(),
            message: "the scene has no exploration mission".into(),
            fix: "add `mission: Explore(planner: Frontier)` and `mapping: ()` (see docs/fleet.md)"
                .into(),
        });
    };
    let planners = if options.planners.is_empty() {
        vec![spec.planner]
    } else {
        options.planners.clone()
    };
    let policies = if options.policies.is_empty() {
        vec![base.policy.clone()]
    } else {
        options.policies.clone()
    };
    // A fleet size, planner or policy given twice is one run, as in `bench`.
    let mut asked = BTreeSet::new();
    let runs: Vec<(ExplorePlanner, PolicySpec, usize)> = planners
        .iter()
        .flat_map(|p| {
            policies
                .iter()
                .flat_map(move |q| options.robots.iter().map(move |n| (*p, q.clone(), *n)))
        })
        .filter(|(p, q, n)| asked.insert((p.name(), q.ron.clone(), *n)))
        .collect();
    if options.render.is_some() && runs.len() != 1 {
        return Err(FleetError::Scene {
            scene: options.scene.display().to_string(),
            message: format!("--render draws one run, {} were asked", runs.len()),
            fix: "give one fleet size, one planner and one policy with --render".into(),
        });
    }
    // Results depend on the scene and the tick budget; the fleets, planners and policies
    // may grow between invocations.
    let fp = fingerprint(&[&text, &base.max_steps.to_le_bytes()]);
    let folder = RunFolder::new(&options.out, MANIFEST, FORMAT);
    let _lock = folder.lock()?;
    folder.open(true, "fleet study", same_fingerprint(fp))?;
    folder.write(json!({
        "scene": options.scene.display().to_string(),
        "fingerprint": format!("{fp:016x}"),
        "max_steps": base.max_steps,
        "results": "results.jsonl",
    }))?;
    let results_path = options.out.join("results.jsonl");
    let mut results = read_results(&results_path)?;
    let mut appender = JsonLinesAppender::open(&results_path)
        .map_err(|e| file_error(&results_path)(e.to_string()))?;
    let done: BTreeSet<(String, String, usize)> = results.iter().map(FleetRun::key).collect();
    let todo: Vec<_> = runs
        .iter()
        .filter(|(p, q, n)| !done.contains(&(p.name().to_string(), q.ron.clone(), *n)))
        .cloned()
        .collect();
    if todo.len() < runs.len() {
        progress(&format!(
            "{} of {} runs already in {}",
            runs.len() - todo.len(),
            runs.len(),
            results_path.display()
        ));
    }
    for (k, (planner, policy, robots)) in todo.iter().enumerate() {
        let scene = fleet_scene(&base, *robots, *planner, policy)?;
        let name = format!("{}-{}-{robots}", planner.name(), policy_slug(policy));
        let mesh_name = format!("runs/{name}.ply");
        let mesh_path = options.out.join(&mesh_name);
        if options.meshes {
            std::fs::create_dir_all(options.out.join("runs"))
                .map_err(|e| file_error(&options.out)(e.to_string()))?;
        }
        let label = format!(
            "[{}/{}] {} robots, {}, {}",
            k + 1,
            todo.len(),
            robots,
            planner.name(),
            policy.ron
        );
        let mut last = Instant::now();
        let mut run = run_one(
            scene,
            options.threads,
            options.meshes.then_some(mesh_path.as_path()),
            options.render.as_deref(),
            &mut |tick, max, coverage| {
                if last.elapsed().as_secs_f64() >= 10.0 {
                    last = Instant::now();
                    progress(&format!(
                        "{label}: tick {tick}/{max}, coverage {:.1}%",
                        coverage * 100.0
                    ));
                }
            },
        )?;
        run.mesh = options.meshes.then_some(mesh_name);
        progress(&format!(
            "{label}: {} ticks, coverage {:.1}%, 95% at {}, {:.0} m, {:.1} s",
            run.ticks,
            run.coverage * 100.0,
            run.time_to_95
                .map_or_else(|| "—".to_string(), |t| format!("tick {t}")),
            run.metres,
            run.seconds
        ));
        appender
            .append_synced(&run)
            .map_err(|e| file_error(&results_path)(e.to_string()))?;
        results.push(run);
    }
    let wanted: BTreeSet<(String, String, usize)> = runs
        .iter()
        .map(|(p, q, n)| (p.name().to_string(), q.ron.clone(), *n))
        .collect();
    let mut selected: Vec<FleetRun> = results
        .into_iter()
        .filter(|r| wanted.contains(&r.key()))
        .collect();
    selected.sort_by_key(FleetRun::key);
    if let Some(doc) = &options.doc {
        write_report(doc, &options.scene, &base, &selected)?;
        progress(&format!("wrote {}", doc.display()));
    }
    Ok(selected)
}

/// A file-name form of a policy: `Pibt(swap: true)` → `pibt-swap-true`.
fn policy_slug(p: &PolicySpec) -> String {
    let s: String = p
        .ron
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    s.split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// Speed-up of each run against the one-robot run of the same planner and policy, by time to
/// `share` coverage (`None` where either run never got there or there is no one-robot run).
pub fn speed_ups(runs: &[FleetRun], share95: bool) -> BTreeMap<(String, String, usize), f64> {
    let time = |r: &FleetRun| if share95 { r.time_to_95 } else { r.time_to_90 };
    let mut out = BTreeMap::new();
    for r in runs {
        let one = runs
            .iter()
            .find(|o| o.robots == 1 && o.planner == r.planner && o.policy == r.policy);
        if let (Some(one), Some(t)) = (one.and_then(time), time(r)) {
            out.insert(r.key(), one as f64 / t.max(1) as f64);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(planner: &str, robots: usize, t95: Option<u32>) -> FleetRun {
        FleetRun {
            planner: planner.into(),
            policy: "Pibt()".into(),
            robots,
            ticks: 100,
            tick_seconds: 0.5,
            reached_target: t95.is_some(),
            coverage: 0.95,
            visible_share: 0.9,
            time_to_90: t95.map(|t| t - 5),
            time_to_95: t95,
            metres: 10.0,
            precision: 0.9,
            recall: 0.95,
            fscore: 0.92,
            physical_collisions: 0,
            grid_collisions: 0,
            validator: None,
            goals_given: 3,
            goals_reached: 3,
            reassignments: 0,
            images: 10,
            image_bytes: 100,
            update_bytes: 50,
            seconds: 1.0,
            build_seconds: 0.1,
            loop_seconds: 0.8,
            evaluation_seconds: 0.1,
            capture_seconds: 0.5,
            mapping_seconds: 0.2,
            explore_seconds: 0.1,
            curve: vec![(0, 0.0, 0.0), (100, 0.95, 10.0)],
            mesh: None,
        }
    }

    #[test]
    fn speed_ups_divide_the_one_robot_time_within_a_planner_and_policy() {
        let runs = vec![
            run("Frontier", 1, Some(400)),
            run("Frontier", 4, Some(125)),
            run("Frontier", 8, None),
            run("Sweep", 4, Some(100)),
        ];
        let up = speed_ups(&runs, true);
        assert_eq!(up[&("Frontier".into(), "Pibt()".into(), 1)], 1.0);
        assert_eq!(up[&("Frontier".into(), "Pibt()".into(), 4)], 3.2);
        assert!(!up.contains_key(&("Frontier".into(), "Pibt()".into(), 8)));
        // No one-robot sweep: no speed-up.
        assert!(!up.contains_key(&("Sweep".into(), "Pibt()".into(), 4)));
        assert_eq!(
            policy_slug(&PolicySpec::parse("Pibt(swap: true)").unwrap()),
            "pibt-swap-true"
        );
    }
}
