//! `panofleet bench`: runs a sweep of policies × FOVs × agent counts × instances over a suite
//! (DCC test set, MovingAI maps, random instances) and writes per-episode records,
//! summaries and plots (see docs/benchmarking.md).

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use super::CliError;
use panofleet_engine::limits;
use panofleet_lab::bench::{BenchConfig, Suite, SuiteChoice, spec};

/// Arguments of `panofleet bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Suite: dcc-testset, movingai, random or pogema [default: movingai with --map, random
    /// with --density, else dcc-testset].
    #[arg(long)]
    suite: Option<String>,
    /// Folder holding the suites' data (dcc-testset/, movingai/, pogema/) [default:
    /// $PANOFLEET_SHARED/data, else ../shared/data].
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    /// Results folder (episodes.jsonl, summary.csv/.md, plots/); a rerun resumes it.
    #[arg(long, value_name = "DIR", default_value = "out/bench")]
    out: PathBuf,
    /// Policies, comma-separated: names (greedy, pibt, lacam, dcc) or scene values
    /// ('Lacam(refine: true)').
    #[arg(long, default_value = "greedy")]
    policy: String,
    /// Fields of view (odd window sides), comma-separated.
    #[arg(long, default_value = "9")]
    fov: String,
    /// Agent counts, comma-separated [default: 4,8,16,32,64 (dcc-testset), 4,8,16,32
    /// (random), 100,200,400 (movingai), 8,16,24,32,48,64 (pogema)].
    #[arg(long)]
    agents: Option<String>,
    /// Instances: a count (500 = 0..500), a range (0..100, 1..=12) or a list (0,3,7)
    /// [default: every instance of the test set, the random-k scenarios of a MovingAI map,
    /// 500 random instances].
    #[arg(long)]
    instances: Option<String>,
    /// Map sides of the DCC test set or of random maps, comma-separated [default: 40,80
    /// (dcc-testset), 80 (random)].
    #[arg(long, visible_alias = "size", value_name = "SIDES")]
    sizes: Option<String>,
    /// Obstacle density of random maps [default: 0.3].
    #[arg(long)]
    density: Option<f64>,
    /// MovingAI maps: .map files or names under DATA/movingai/ (e.g. random-32-32-20).
    #[arg(long, num_args = 1.., value_name = "MAP")]
    map: Vec<String>,
    /// MovingAI scenario files [default: every <map>-random-<k>.scen beside each map].
    #[arg(long, num_args = 1.., value_name = "SCEN")]
    scen: Vec<String>,
    /// POGEMA sets, comma-separated: random, mazes [default: random].
    #[arg(long, value_name = "SETS")]
    sets: Option<String>,
    /// Root seed: policy tie-breaks and the random suite's instances.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Episode length limit, ticks [default: 256; on MovingAI maps 2 × (height + width) when
    /// larger; 128 on POGEMA's].
    #[arg(long)]
    max_steps: Option<u32>,
    /// Skip the continuous check of robot bodies (physical collisions stay 0).
    #[arg(long)]
    no_physics: bool,
    /// Episodes run at once [default: all cores].
    #[arg(long)]
    jobs: Option<usize>,
    /// Run shard K of N (1 ≤ K ≤ N) of the sweep, e.g. --shard $SLURM_ARRAY_TASK_ID/8.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Do not draw plots.
    #[arg(long)]
    no_plots: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Turns the arguments into a sweep.
pub fn config(args: &BenchArgs) -> Result<BenchConfig, CliError> {
    let suite = Suite::choose(&SuiteChoice {
        name: args.suite.clone(),
        data: args.data.clone().unwrap_or_else(spec::default_data_dir),
        sizes: match &args.sizes {
            Some(s) => Some(spec::parse_counts("--sizes", s, "40,80")?),
            None => None,
        },
        density: args.density,
        sets: args
            .sets
            .as_ref()
            .map(|s| s.split(',').map(|x| x.trim().to_string()).collect()),
        maps: args.map.clone(),
        scens: args.scen.clone(),
    })?;
    let mut c = BenchConfig::new(suite, args.out.clone());
    c.policies = spec::split_policies(&args.policy)?;
    c.fovs = spec::parse_fovs(&args.fov)?;
    c.agents = match &args.agents {
        Some(a) => Some(
            spec::parse_counts("--agents", a, "4,8,16,32")?
                .into_iter()
                .map(|n| n as usize)
                .collect(),
        ),
        None => None,
    };
    c.instances = match &args.instances {
        Some(i) => Some(spec::parse_instances(i)?),
        None => None,
    };
    c.max_steps = args.max_steps;
    c.physics = !args.no_physics;
    c.seed = args.seed;
    if let Some(j) = args.jobs {
        if j == 0 {
            return Err(CliError::Usage(
                "--jobs 0: at least one episode must run at a time; use --jobs 1 or more".into(),
            ));
        }
        limits::check_threads("--jobs", j).map_err(CliError::Usage)?;
        c.jobs = j;
    }
    if let Some(m) = args.max_steps
        && m > limits::MAX_STEPS
    {
        return Err(CliError::Usage(format!(
            "--max-steps {m} is more than the limit of {} ticks; use a shorter episode",
            limits::MAX_STEPS
        )));
    }
    c.shard = match &args.shard {
        Some(s) => Some(spec::parse_shard(s)?),
        None => None,
    };
    c.plots = !args.no_plots;
    c.progress = !args.quiet;
    Ok(c)
}

pub fn run(args: BenchArgs, w: &mut dyn Write) -> Result<(), CliError> {
    // run_bench refuses an output folder that is one of the suite's inputs.
    let config = config(&args)?;
    let report = panofleet_lab::bench::run_bench(&config)?;
    let shard = config
        .shard
        .map_or(String::new(), |s| format!(" (shard {s})"));
    outln!(
        w,
        "{} episodes in the sweep{shard}: ran {}, skipped {} already in {}",
        report.planned,
        report.ran,
        report.skipped,
        config.out.display()
    );
    if report.torn_bytes > 0 {
        outln!(
            w,
            "trimmed an interrupted last line ({} bytes) from episodes.jsonl; its episode ran again",
            report.torn_bytes
        );
    }
    if report.ran > 0 {
        outln!(
            w,
            "{:.2} s for {} episodes: {:.1} episodes/s on {} worker threads",
            report.elapsed.as_secs_f64(),
            report.ran,
            report.episodes_per_second(),
            report.jobs
        );
    }
    let validated: usize = report.summary.iter().map(|r| r.validated).sum();
    let rejected: usize = report.summary.iter().map(|r| r.validation_failures).sum();
    outln!(
        w,
        "validator: {validated} episodes checked, {rejected} rejected{}",
        if report.validation_failures > 0 {
            format!(
                " ({} in this run; see validation_error in episodes.jsonl)",
                report.validation_failures
            )
        } else {
            String::new()
        }
    );
    outln!(
        w,
        "wrote {} records, summary.csv, summary.md and {} plot files",
        report.records,
        report.plots.len()
    );
    for r in &report.summary {
        outln!(
            w,
            "  {:<22} fov {:>2}  {:<20} {:>4} agents  {:>4} eps  solved {:>5.1}%  success {:>5.1}%  steps {:>6.1}  r' {:.3}",
            r.policy,
            r.fov,
            r.map,
            r.agents,
            r.episodes,
            r.solved_rate * 100.0,
            r.success_rate * 100.0,
            r.mean_steps,
            r.normalized_success_rate
        );
    }
    if rejected > 0 {
        return Err(panofleet_lab::bench::BenchError::Rejected {
            count: rejected,
            path: config.out.join(panofleet_lab::bench::store::EPISODES_FILE),
        }
        .into());
    }
    Ok(())
}
