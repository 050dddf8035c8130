//! The benchmark harness behind `panofleet bench` and `panofleet merge`: sweeps of policies ×
//! FOVs × maps × agent counts × instances over a suite, run in parallel (one world per
//! episode), resumable, splittable into shards, with per-episode records, summaries (r' of
//! thesis eq. 2.6) and plots (thesis Figures 2.2–2.6, Table 2.2). See docs/benchmarking.md.

mod merge;
mod policies;
pub mod records;
mod report;
mod runner;
pub mod spec;
pub mod store;
pub mod suite;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use panofleet_engine::io::{Input, check_output_folder};
use panofleet_engine::prelude::Fov;
use records::{EpisodeKey, EpisodeRecord, GroupSummary, summarize_groups};

pub use crate::plot::bench_figures::write_plots;
pub use merge::{MergeReport, merge};
pub use report::{summary_csv, summary_markdown};
pub use spec::Shard;
pub use suite::{Suite, SuiteChoice};

use runner::Episode;
use store::{Manifest, SweepSettings};

/// Why a sweep or a merge could not be done.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A command-line argument is wrong.
    #[error("{flag}: {message}; {fix}")]
    Argument {
        /// The flag.
        flag: String,
        /// What is wrong.
        message: String,
        /// How to fix it.
        fix: String,
    },
    /// A data file or folder is missing or does not fit the sweep.
    #[error("{}: {message}; {fix}", path.display())]
    Data {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
        /// How to fix it.
        fix: String,
    },
    /// A map or scenario file is malformed.
    #[error(transparent)]
    Map(#[from] panofleet_engine::map::MapError),
    /// The output folder's manifest cannot be read or written, or is another run's.
    #[error(transparent)]
    Folder(#[from] panofleet_engine::io::RunFolderError),
    /// The output folder is one of the suite's inputs, or inside one.
    #[error(transparent)]
    Output(#[from] panofleet_engine::io::OutputError),
    /// An episode's world could not be built (e.g. the policy refuses its settings).
    #[error("{episode}: {source}")]
    Episode {
        /// Which episode.
        episode: String,
        /// Why.
        source: Box<panofleet_engine::builder::SimError>,
    },
    /// An episode panicked (a bug in a policy or system).
    #[error("{episode}: panicked: {message}")]
    Panic {
        /// Which episode.
        episode: String,
        /// The panic message.
        message: String,
    },
    /// A results file is corrupted or from another sweep.
    #[error("{}:{line}: {message}; {fix}", path.display())]
    Results {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
        /// How to fix it.
        fix: String,
    },
    /// A file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// An output could not be written.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        /// The output.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The independent validator rejected episodes (the results are written).
    #[error("the independent validator rejected {count} episodes; see validation_error in {}", path.display())]
    Rejected {
        /// How many.
        count: usize,
        /// The records.
        path: PathBuf,
    },
    /// A plot could not be drawn.
    #[error("{}: cannot draw the plot: {message}", path.display())]
    Plot {
        /// The plot file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// A sweep: every policy × FOV on every instance of the suite for every agent count.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    /// Where the instances come from.
    pub suite: Suite,
    /// Policies as given (`greedy`, `Lacam(refine: true)`).
    pub policies: Vec<String>,
    /// Fields of view.
    pub fovs: Vec<Fov>,
    /// Agent counts (`None`: the suite's defaults).
    pub agents: Option<Vec<usize>>,
    /// Instance numbers (`None`: all the suite has; 0..500 for the random suite).
    pub instances: Option<Vec<u64>>,
    /// Episode length limit, ticks (`None`: 256, or 2 × (height + width) if larger on
    /// MovingAI maps).
    pub max_steps: Option<u32>,
    /// Check robot bodies for contacts (physical collisions).
    pub physics: bool,
    /// Root seed: policy tie-breaks and the random suite's instances.
    pub seed: u64,
    /// Worker threads (episodes at once).
    pub jobs: usize,
    /// Run only this shard of the sweep.
    pub shard: Option<Shard>,
    /// The output folder.
    pub out: PathBuf,
    /// Draw the plots.
    pub plots: bool,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
}

impl BenchConfig {
    /// A sweep of `suite` with greedy at FOV 9, all cores, into `out`.
    pub fn new(suite: Suite, out: impl Into<PathBuf>) -> Self {
        Self {
            suite,
            policies: vec!["greedy".into()],
            fovs: vec![Fov::DEFAULT],
            agents: None,
            instances: None,
            max_steps: None,
            physics: true,
            seed: 0,
            jobs: std::thread::available_parallelism().map_or(1, |n| n.get()),
            shard: None,
            out: out.into(),
            plots: true,
            progress: true,
        }
    }

    fn settings(&self) -> SweepSettings {
        SweepSettings {
            suite: self.suite.name().into(),
            max_steps: self.max_steps,
            physics: self.physics,
            seed: self.seed,
            density: match &self.suite {
                Suite::Random { density, .. } => Some(*density),
                _ => None,
            },
        }
    }
}

/// What a sweep did.
#[derive(Clone, Debug)]
pub struct BenchReport {
    /// Episodes in the sweep (in this shard).
    pub planned: usize,
    /// Episodes run now.
    pub ran: usize,
    /// Episodes skipped because the folder already held them.
    pub skipped: usize,
    /// Records in the folder now (this sweep and earlier ones).
    pub records: usize,
    /// Episodes of this run the validator rejected.
    pub validation_failures: usize,
    /// Bytes of a torn last line trimmed from `episodes.jsonl`.
    pub torn_bytes: usize,
    /// Wall time of the episodes run now.
    pub elapsed: Duration,
    /// Worker threads used.
    pub jobs: usize,
    /// Summary rows written.
    pub summary: Vec<GroupSummary>,
    /// Plot files written.
    pub plots: Vec<PathBuf>,
}

impl BenchReport {
    /// Episodes per second of the episodes run now.
    pub fn episodes_per_second(&self) -> f64 {
        self.ran as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }
}

/// Checks that `dir` may hold results of `settings`: a new folder, or one whose
/// `sweep.json` has the same settings.
fn check_manifest(dir: &Path, settings: &SweepSettings) -> Result<(), BenchError> {
    if let Some(m) = store::read_manifest(dir)?
        && &m.settings != settings
    {
        return Err(BenchError::Data {
            path: dir.join(store::MANIFEST_FILE),
            message: format!(
                "the folder holds a sweep with other settings ({}), this run has {}",
                describe_settings(&m.settings),
                describe_settings(settings)
            ),
            fix: "use another --out folder, or the same --max-steps, --seed, --density, --no-physics and suite".into(),
        });
    }
    Ok(())
}

pub(crate) fn describe_settings(s: &SweepSettings) -> String {
    format!(
        "suite {}, max steps {}, seed {}, physics {}{}",
        s.suite,
        s.max_steps.map_or("default".to_string(), |m| m.to_string()),
        s.seed,
        if s.physics { "on" } else { "off" },
        s.density
            .map_or(String::new(), |d| format!(", density {d}"))
    )
}

pub(crate) fn rewrite_outputs(
    dir: &Path,
    records: &mut [EpisodeRecord],
    plots: bool,
) -> Result<(Vec<GroupSummary>, Vec<PathBuf>), BenchError> {
    store::sort_records(records);
    store::write_episodes(&dir.join(store::EPISODES_FILE), records)?;
    let rows = summarize_groups(records);
    report::write_summaries(dir, &rows, "Bench summary")?;
    let files = if plots {
        write_plots(&rows, &dir.join(store::PLOTS_DIR))?
    } else {
        Vec::new()
    };
    Ok((rows, files))
}

/// Runs the sweep `config` into `config.out`: skips the episodes the folder already holds,
/// appends each finished episode to `episodes.jsonl`, then rewrites it in canonical order and
/// regenerates the summaries and plots from every record in the folder.
pub fn run_bench(config: &BenchConfig) -> Result<BenchReport, BenchError> {
    let inputs: Vec<Input> = config
        .suite
        .inputs()
        .into_iter()
        .map(|(role, path)| Input::new(role, path))
        .collect();
    check_output_folder(&config.out, &inputs)?;
    if config.policies.is_empty() {
        return Err(BenchError::Argument {
            flag: "--policy".into(),
            message: "no policy given".into(),
            fix: "name at least one, e.g. --policy greedy".into(),
        });
    }
    if config.fovs.is_empty() {
        return Err(BenchError::Argument {
            flag: "--fov".into(),
            message: "no field of view given".into(),
            fix: "give at least one, e.g. --fov 9".into(),
        });
    }
    if config.max_steps == Some(0) {
        return Err(BenchError::Argument {
            flag: "--max-steps".into(),
            message: "0 ticks leave no episode to run".into(),
            fix: "use at least 1, e.g. --max-steps 256".into(),
        });
    }
    let settings = config.settings();
    // Refused at once when the folder holds another sweep; checked again under the lock.
    check_manifest(&config.out, &settings)?;
    let agents = config
        .agents
        .clone()
        .unwrap_or_else(|| config.suite.default_agents());
    let tasks: Vec<Arc<suite::Task>> = suite::tasks(
        &config.suite,
        &agents,
        config.instances.as_deref(),
        config.seed,
    )?
    .into_iter()
    .map(Arc::new)
    .collect();
    if tasks.is_empty() {
        return Err(BenchError::Argument {
            flag: "--instances".into(),
            message: "the sweep selects no instance".into(),
            fix: "select at least one instance".into(),
        });
    }
    policies::check_fovs(&config.fovs, &tasks)?;
    let policies = policies::resolve_policies(&config.policies, &config.fovs)?;
    let sweep = tasks.len() as u128 * policies.len() as u128 * config.fovs.len() as u128;
    if sweep > panofleet_engine::limits::SWEEP_EPISODES as u128 {
        return Err(BenchError::Argument {
            flag: "--instances".into(),
            message: format!(
                "the sweep has {sweep} episodes ({} instances × {} policies × {} FOVs), more than the limit of {}",
                tasks.len(),
                policies.len(),
                config.fovs.len(),
                panofleet_engine::limits::SWEEP_EPISODES
            ),
            fix: "select fewer instances, agent counts, policies or FOVs, or run the parts into separate folders and merge them".into(),
        });
    }
    let mut episodes: Vec<Episode> = Vec::new();
    for task in &tasks {
        for policy in &policies {
            for &fov in &config.fovs {
                episodes.push(Episode {
                    key: EpisodeKey {
                        map: task.map.clone(),
                        agents: task.agents,
                        policy: policy.ron.clone(),
                        fov: fov.side(),
                        instance: task.instance,
                    },
                    fov,
                    task: task.clone(),
                    policy: policy.clone(),
                    seed: config.seed,
                    max_steps: config.max_steps,
                    physics: config.physics,
                });
            }
        }
    }
    episodes.sort_by(|a, b| a.key.cmp(&b.key));
    episodes.dedup_by(|a, b| a.key == b.key);
    if let Some(shard) = config.shard {
        episodes = episodes
            .into_iter()
            .enumerate()
            .filter(|(i, _)| shard.owns(*i))
            .map(|(_, e)| e)
            .collect();
    }
    // One run at a time in a folder: a second one would append beside this one and both
    // would rewrite the file from what they loaded, losing the other's records.
    let _lock = store::run_folder(&config.out).lock()?;
    check_manifest(&config.out, &settings)?;
    let jsonl = config.out.join(store::EPISODES_FILE);
    let loaded = store::read_episodes(&jsonl, true)?;
    let done: std::collections::HashMap<EpisodeKey, &EpisodeRecord> =
        loaded.records.iter().map(|r| (r.key(), r)).collect();
    // A record of this sweep's episode that was run with other settings (its folder's
    // sweep.json lost or replaced) is not reused under these.
    for e in &episodes {
        if let Some(r) = done.get(&e.key) {
            let max_steps = e.max_steps.unwrap_or(e.task.default_max_steps);
            let physics = r.physics.unwrap_or(e.physics);
            if r.seed != e.seed || r.max_steps != max_steps || physics != e.physics {
                return Err(BenchError::Data {
                    path: jsonl.clone(),
                    message: format!(
                        "it holds {} run with seed {}, max steps {}, physics {}, but this sweep has seed {}, max steps {max_steps}, physics {}",
                        e.describe(),
                        r.seed,
                        r.max_steps,
                        if physics { "on" } else { "off" },
                        e.seed,
                        if e.physics { "on" } else { "off" }
                    ),
                    fix:
                        "use another --out folder, or the flags the folder's records were run with"
                            .into(),
                });
            }
        }
    }
    store::write_manifest(&config.out, &Manifest::new(settings, config.shard))?;
    let planned = episodes.len();
    let pending: Vec<Episode> = episodes
        .into_iter()
        .filter(|e| !done.contains_key(&e.key))
        .collect();
    drop(done);
    let skipped = planned - pending.len();
    let torn_bytes = loaded.torn_bytes;
    drop(loaded);
    let bar = if config.progress {
        indicatif::ProgressBar::new(pending.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} episodes, eta {eta} {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let mut appender = store::Appender::open(&jsonl)?;
    let mut failures = 0usize;
    let started = Instant::now();
    let jobs = config.jobs.max(1);
    let result = runner::run_parallel(&pending, jobs, |_, record| {
        appender.append(&record)?;
        if record.valid == Some(false) {
            failures += 1;
            bar.set_message(format!("{failures} rejected by the validator"));
        }
        bar.inc(1);
        Ok(())
    });
    let elapsed = started.elapsed();
    bar.finish_and_clear();
    drop(appender);
    result?;
    // The file is the record: the summaries come from what it holds now (every line
    // appended, by this run and before it), not from what was loaded at the start.
    let mut records = store::read_episodes(&jsonl, false)?.records;
    let (summary, plots) = rewrite_outputs(&config.out, &mut records, config.plots)?;
    Ok(BenchReport {
        planned,
        ran: pending.len(),
        skipped,
        records: records.len(),
        validation_failures: failures,
        torn_bytes,
        elapsed,
        jobs: jobs.min(pending.len().max(1)),
        summary,
        plots,
    })
}
