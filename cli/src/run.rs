//! `panofleet run <scene.ron>`: runs a scene headless and prints a summary; optionally
//! records the trajectory (JSON lines) and renders a PNG or an animated GIF.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use panofleet::engine::io::{Input, check_output_file, write_atomic};
use panofleet::prelude::*;
use panofleet::render::topdown;
use panofleet::systems::metrics::{TrajectoryLog, summarize};

use super::CliError;

/// Arguments of `panofleet run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// The scene file (RON).
    scene: PathBuf,
    /// Write the trajectory as JSON lines (a header, then one line per tick).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Draw the grid, agents, goals and FOV windows: a .png of the final state or an
    /// animated .gif of the episode.
    #[arg(long, value_name = "FILE")]
    render: Option<PathBuf>,
    /// Override the scene's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override the scene's max_steps.
    #[arg(long)]
    max_steps: Option<u32>,
    /// Threads for the data-parallel systems (results do not depend on it).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Replace an existing output file that panofleet did not write.
    #[arg(long)]
    force: bool,
    /// Print the summary as one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `panofleet run`.
pub fn run(args: RunArgs, w: &mut dyn Write) -> Result<(), CliError> {
    let inputs = [Input::new("scene", &args.scene)];
    for file in [&args.record, &args.render].into_iter().flatten() {
        check_output_file(file, &inputs, args.force)?;
    }
    let gif = match &args.render {
        Some(p) => match p
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("png") => false,
            Some("gif") => true,
            _ => {
                return Err(CliError::Usage(format!(
                    "--render {}: the file must end in .png or .gif",
                    p.display()
                )));
            }
        },
        None => false,
    };
    panofleet_engine::limits::check_threads("--threads", args.threads).map_err(CliError::Usage)?;
    let mut scene = Scene::load(&args.scene).map_err(SimError::from)?;
    if let Some(s) = args.seed {
        scene.seed = s;
    }
    if let Some(m) = args.max_steps {
        super::check_max_steps(m)?;
        scene.max_steps = m;
        scene.validate_settings().map_err(SimError::from)?;
    }
    let fov = scene.fov;
    let mut sim = Sim::builder(scene)
        .add_plugins(DefaultPlugins)
        .threads(args.threads)
        .build()?;
    if args.record.is_some() {
        sim.world_mut().insert_resource(TrajectoryLog::default());
    }
    let map = sim.resource::<OccupancyGrid>().map.clone();
    let starts: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
    let goals: Vec<Cell> = sim.agents().iter().map(|a| a.goal).collect();
    let style = topdown::TopdownStyle::fit(&map, 640);
    let mut frames = Vec::new();
    if gif {
        frames.push(topdown::draw(&map, &starts, &goals, fov, style));
    }
    let t0 = Instant::now();
    let mut ticks = 0u64;
    while sim.tick() {
        ticks += 1;
        if gif {
            let pos: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
            frames.push(topdown::draw(&map, &pos, &goals, fov, style));
        }
    }
    let wall = t0.elapsed();
    let summary = summarize(&mut sim);
    if let Some(path) = &args.record {
        let log = sim.resource::<TrajectoryLog>().clone();
        write_atomic(path, |w| log.write_jsonl(w, &map, &starts, &goals)).map_err(|source| {
            CliError::Write {
                path: path.clone(),
                source,
            }
        })?;
    }
    if let Some(path) = &args.render {
        let result = if gif {
            write_atomic(path, |w| {
                topdown::encode_gif(&frames, 120, w).map_err(std::io::Error::other)
            })
        } else {
            let pos: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
            let img = topdown::draw(&map, &pos, &goals, fov, style);
            topdown::png_bytes(&img)
                .map_err(std::io::Error::other)
                .and_then(|bytes| write_atomic(path, |w| w.write_all(&bytes)))
        };
        result.map_err(|source| CliError::Write {
            path: path.clone(),
            source,
        })?;
    }
    // Which network file played (a learned policy's result depends on it).
    let weights = sim
        .world()
        .get_resource::<panofleet_dcc::DccWeightsFile>()
        .map(|f| f.0.clone());
    let agent_steps = ticks as f64 * summary.agents as f64;
    let rate = agent_steps / wall.as_secs_f64().max(1e-9);
    if args.json {
        let mut v = serde_json::to_value(&summary).expect("summary serialises");
        v["wall_seconds"] = serde_json::json!(wall.as_secs_f64());
        v["agent_steps_per_second"] = serde_json::json!(rate);
        v["policy"] = serde_json::json!(sim.policy_name());
        if let Some(f) = &weights {
            v["weights"] = serde_json::json!(f.display().to_string());
        }
        outln!(w, "{v}");
    } else {
        outln!(w, "scene        {}", args.scene.display());
        outln!(w, "policy       {}", sim.policy_name());
        if let Some(f) = &weights {
            outln!(w, "weights      {}", f.display());
        }
        outln!(w, "agents       {}", summary.agents);
        outln!(w, "solved       {}", summary.solved);
        outln!(
            w,
            "at goal      {}/{} ({:.1}%)",
            summary.agents_at_goal,
            summary.agents,
            summary.success_rate * 100.0
        );
        outln!(w, "steps        {}", summary.steps);
        outln!(
            w,
            "sum of costs {} (lower bound {}, ratio {:.3})",
            summary.sum_of_costs,
            summary.soc_lower_bound,
            summary.soc_ratio()
        );
        outln!(w, "makespan     {}", summary.makespan);
        outln!(w, "goals        {} reached", summary.goals_reached);
        outln!(
            w,
            "collisions   {} grid, {} physical",
            summary.grid_collisions,
            summary.physical_collisions
        );
        outln!(w, "comm pairs   {}", summary.comm_pairs);
        outln!(w, "policy time  {:.1} µs/step", summary.step_time_us);
        outln!(
            w,
            "wall time    {:.3} s ({:.0} agent-steps/s)",
            wall.as_secs_f64(),
            rate
        );
    }
    Ok(())
}
