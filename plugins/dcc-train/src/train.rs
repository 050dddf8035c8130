//! The training run: the imitation stage (rounds of LaCAM expert episodes whose hidden states
//! and communication masks come from the network of the moment, trained with the DQfD loss),
//! then the DQN stage (ε-greedy actor threads over crossbeam channels, each with its own ECS
//! world, prioritized replay of agent-0 sequences, the curriculum); checkpoints written
//! atomically and resumed, a CSV log and a progress bar.
//!
//! Reproducibility: the imitation stage is bit-identical for a config and seed (episodes are
//! generated in parallel but collected in order; batches come from the stream
//! (`seed`, `"train.sample"`, step)); a resumed run continues exactly because checkpoints are
//! taken at round boundaries. The DQN stage runs in rounds too (every actor plays one episode
//! with the weights of the round's start while the learner trains on the rounds before, a
//! fixed number of steps per added transition), so it is the same for any thread timing and
//! resumes exactly from a checkpoint that holds the replay buffer.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use burn::tensor::Device;
use crossbeam::channel;
use panofleet_dcc::DccWeights;
use panofleet_dcc::network::DccNetwork;
use panofleet_engine::fov::Fov;
use panofleet_engine::rng::stream;
use serde::{Deserialize, Serialize};

use crate::config::{LearnerConfig, TrainConfig};
use crate::curriculum::Curriculum;
use crate::episodes::{Driver, Episode, EpisodeSpec, Recorded, draw_episode, play_episode};
use crate::learner::{Learner, StepStats};
use crate::replay::{Replay, Sequence};

/// A run that cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Weights could not be read or written.
    #[error(transparent)]
    Weights(#[from] panofleet_dcc::WeightsError),
    /// The optimizer state.
    #[error(transparent)]
    Learner(#[from] crate::learner::LearnerError),
    /// An output file.
    #[error("{file}: {message}")]
    Io {
        /// The file.
        file: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A checkpoint that does not belong to this config.
    #[error("{file}: {message}; {fix}")]
    Checkpoint {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
        /// What to do.
        fix: String,
    },
    /// An episode could not be played.
    #[error(transparent)]
    Episode(#[from] crate::episodes::EpisodeError),
    /// The checkpointed replay buffer.
    #[error(transparent)]
    Replay(#[from] crate::replay::ReplayFileError),
}

/// The DQN stage's replay buffer in a checkpoint.
const REPLAY_FILE: &str = "replay.bin";
/// The DQN stage's demonstrations in a checkpoint.
const DEMOS_FILE: &str = "demos.bin";
/// The weights the DQN round in flight at the checkpoint was dispatched with.
const ACTOR_WEIGHTS: &str = "actor.safetensors";

/// What a DQN-stage checkpoint holds beyond the learner.
pub struct DqnCheckpoint<'a> {
    /// The actors' replay.
    pub replay: &'a Replay,
    /// The demonstrations, when the stage has them.
    pub demos: Option<&'a Replay>,
    /// The weights the round in flight plays with.
    pub published: &'a DccWeights,
}

fn io_err(file: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// Where a run stands; saved in every checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunState {
    /// The config the run was started with (a resume with another config is refused).
    pub config: TrainConfig,
    /// Learner steps done (both stages).
    pub step: u64,
    /// Imitation rounds done.
    pub rounds: u64,
    /// Episodes played (expert, evaluation and actor).
    pub episodes: u64,
    /// Transitions learned from (batch samples summed).
    pub samples: u64,
    /// Agent-ticks recorded into the replay.
    pub transitions: u64,
    /// Wall time spent so far, seconds.
    pub wall_s: f64,
    /// The curriculum.
    pub curriculum: Curriculum,
    /// Last evaluation: greedy solved rate on curriculum instances.
    pub eval_solved: f64,
    /// Last imitation agreement with the expert.
    pub agreement: f64,
    /// Last loss.
    pub loss: f64,
    /// DQN rounds taken into the replay.
    #[serde(default)]
    pub dqn_rounds: u64,
    /// Solved flags of the last 100 actor episodes.
    #[serde(default)]
    pub solved_window: std::collections::VecDeque<bool>,
    /// Learner step of the last checkpoint.
    #[serde(default)]
    pub checkpoint_step: u64,
}

/// The files of a run folder.
pub struct RunFiles {
    /// The folder.
    pub dir: PathBuf,
}

impl RunFiles {
    fn checkpoint(&self) -> PathBuf {
        self.dir.join("checkpoint")
    }
    /// The CSV log.
    pub fn log(&self) -> PathBuf {
        self.dir.join("log.csv")
    }
    /// The final weights.
    pub fn weights(&self) -> PathBuf {
        self.dir.join("weights.safetensors")
    }
    /// The training record.
    pub fn record(&self) -> PathBuf {
        self.dir.join("record.json")
    }
}

const LOG_HEADER: &str = "step,stage,loss,td_loss,margin_loss,grad_norm,mean_q,agreement,lr,eval_solved,pass_rate,curriculum_stage,frontier_agents,frontier_size,episodes,samples,wall_s";

/// Progress callbacks (the CLI draws a bar).
pub trait Progress {
    /// Called after every learner step with the step and the total.
    fn step(&self, step: u64, total: u64, message: &str);
}

/// No progress display.
pub struct Silent;

impl Progress for Silent {
    fn step(&self, _: u64, _: u64, _: &str) {}
}

/// The training run.
pub struct Trainer {
    config: TrainConfig,
    files: RunFiles,
    learner: Learner,
    state: RunState,
    started: Instant,
    wall_before: f64,
}

fn imitation_curriculum(config: &TrainConfig) -> Curriculum {
    // Imitation covers the whole curriculum range at once: every (agents, side) up to its
    // limits is open.
    let mut c = Curriculum::new(config.curriculum.clone());
    c.open_all(config.imitation.max_agents, config.imitation.max_size);
    c
}

impl Trainer {
    /// A run for `config` into `out`; resumes from `out/checkpoint` when it exists.
    pub fn new(config: TrainConfig, out: &Path, init: Option<&Path>) -> Result<Self, TrainError> {
        std::fs::create_dir_all(out).map_err(io_err(out))?;
        let files = RunFiles {
            dir: out.to_path_buf(),
        };
        let device = Device::flex().autodiff();
        let ckpt = files.checkpoint();
        let (learner, state) = if ckpt.join("state.json").exists() {
            let file = ckpt.join("state.json");
            let text = std::fs::read_to_string(&file).map_err(io_err(&file))?;
            let state: RunState =
                serde_json::from_str(&text).map_err(|e| TrainError::Checkpoint {
                    file: file.clone(),
                    message: format!("unreadable checkpoint state ({e})"),
                    fix: "delete the checkpoint folder to start afresh".into(),
                })?;
            if !extends(&state, &config) {
                return Err(TrainError::Checkpoint {
                    file,
                    message: "the checkpoint was written with another config".into(),
                    fix: format!(
                        "train into another `out` folder, or delete {} to start afresh (only a stage's `steps` may grow on resume)",
                        ckpt.display()
                    ),
                });
            }
            let mut state = state;
            state.config = config.clone();
            let weights = DccWeights::load(&ckpt.join("weights.safetensors"), config.fov)?;
            let target = DccWeights::load(&ckpt.join("target.safetensors"), config.fov)?;
            let mut learner = Learner::new(&weights, config.learner.clone(), device)
                .with_threads(config.learner_threads);
            learner.set_target(&target);
            learner.step = state.step;
            learner.load_optimizer(&ckpt.join("optimizer"))?;
            trim_log(&files.log(), state.step)?;
            (learner, state)
        } else {
            let weights = match init {
                Some(p) => DccWeights::load(p, config.fov)?,
                None => DccWeights::random(config.fov, config.seed),
            };
            let learner = Learner::new(&weights, config.learner.clone(), device)
                .with_threads(config.learner_threads);
            panofleet_engine::io::write_bytes_atomic(
                &files.log(),
                format!("{LOG_HEADER}\n").as_bytes(),
            )
            .map_err(io_err(&files.log()))?;
            let state = RunState {
                config: config.clone(),
                step: 0,
                rounds: 0,
                episodes: 0,
                samples: 0,
                transitions: 0,
                wall_s: 0.0,
                curriculum: Curriculum::new(config.curriculum.clone()),
                eval_solved: 0.0,
                agreement: 0.0,
                loss: 0.0,
                dqn_rounds: 0,
                solved_window: Default::default(),
                checkpoint_step: 0,
            };
            (learner, state)
        };
        let wall_before = state.wall_s;
        Ok(Self {
            config,
            files,
            learner,
            state,
            started: Instant::now(),
            wall_before,
        })
    }

    /// Where the run stands.
    pub fn state(&self) -> &RunState {
        &self.state
    }

    /// Total learner steps of both stages.
    pub fn total_steps(&self) -> u64 {
        self.config.imitation.steps + self.config.dqn.steps
    }

    fn wall(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    /// Runs (or resumes) both stages, then writes the final weights and the record.
    pub fn run(&mut self, progress: &dyn Progress) -> Result<(), TrainError> {
        self.run_to(self.total_steps(), progress)
    }

    /// Runs (or resumes) until `limit` learner steps (at most the config's total), then
    /// writes the weights and the record of where the run stands; a later call with a higher
    /// limit goes on from the checkpoint. The imitation stage stops at the end of a round.
    pub fn run_to(&mut self, limit: u64, progress: &dyn Progress) -> Result<(), TrainError> {
        let limit = limit.min(self.total_steps());
        while self.state.step < self.config.imitation.steps.min(limit) {
            self.imitation_round(progress)?;
        }
        if self.state.step < limit {
            self.dqn(limit, progress)?;
        }
        self.finish()
    }

    /// Runs imitation rounds until at least `steps` learner steps are done (or the stage
    /// ends), checkpointing after each; for tests and staged runs.
    pub fn run_until(&mut self, steps: u64, progress: &dyn Progress) -> Result<(), TrainError> {
        while self.state.step < steps.min(self.config.imitation.steps) {
            self.imitation_round(progress)?;
        }
        Ok(())
    }

    /// Plays `specs` in parallel on the learner's threads, episode i driven by `driver(i)`,
    /// collected in order.
    fn play_all(
        &self,
        network: &Arc<DccNetwork>,
        specs: &[EpisodeSpec],
        driver: impl Fn(usize) -> Driver + Sync,
        recorded: Recorded,
    ) -> Result<Vec<Episode>, TrainError> {
        let threads = self.config.learner_threads.max(1);
        let limit = self.config.learner.team_limit;
        let next = std::sync::atomic::AtomicUsize::new(0);
        let results: Mutex<Vec<Option<Result<Episode, crate::episodes::EpisodeError>>>> =
            Mutex::new((0..specs.len()).map(|_| None).collect());
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::SeqCst);
                        if i >= specs.len() {
                            break;
                        }
                        let r = play_episode(network, &specs[i], driver(i), recorded, limit);
                        results.lock().unwrap()[i] = Some(r);
                    }
                });
            }
        });
        results
            .into_inner()
            .unwrap()
            .into_iter()
            .map(|r| r.expect("every episode ran").map_err(TrainError::from))
            .collect()
    }

    /// One imitation round: fresh expert episodes with the current network's states and
    /// masks, an evaluation of the greedy network, then `refresh_every` learner steps.
    fn imitation_round(&mut self, progress: &dyn Progress) -> Result<(), TrainError> {
        let cfg = self.config.clone();
        let im = &cfg.imitation;
        let network = self.learner.runtime();
        let curriculum = imitation_curriculum(&cfg);
        let round = self.state.rounds;
        let first = round * (im.episodes_per_round as u64 + 1_000_000);
        let draw = |seed: u64,
                    count: u64|
         -> Result<Vec<EpisodeSpec>, crate::episodes::EpisodeError> {
            (0..count)
                .map(|e| draw_episode(&curriculum, seed, first + e, cfg.fov, cfg.max_episode_steps))
                .collect()
        };
        let specs = draw(cfg.seed, im.episodes_per_round as u64)?;
        progress.step(
            self.state.step,
            self.total_steps(),
            &format!("round {round}: LaCAM episodes"),
        );
        // The last `dagger` share of the round is played by the network with LaCAM's labels.
        let cloned = specs.len() - (im.dagger * specs.len() as f64).round() as usize;
        let iterations = im.lacam_iterations;
        let expert = self.play_all(
            &network,
            &specs,
            |i| {
                if i < cloned {
                    Driver::Expert { iterations }
                } else {
                    Driver::Dagger { iterations }
                }
            },
            Recorded::All,
        )?;
        // Greedy evaluation on a quarter as many instances of the same distribution.
        let eval_specs = draw(cfg.seed ^ 0x5eed, (im.episodes_per_round as u64 / 4).max(1))?;
        progress.step(
            self.state.step,
            self.total_steps(),
            &format!("round {round}: evaluation"),
        );
        let eval = self.play_all(
            &network,
            &eval_specs,
            |_| Driver::Network { epsilon: 0.0 },
            Recorded::AgentZero,
        )?;
        self.state.eval_solved =
            eval.iter().filter(|e| e.solved).count() as f64 / eval.len() as f64;
        let (mut replay, added) = replay_of(expert, &cfg.learner);
        self.state.transitions += added;
        self.state.episodes += (specs.len() + eval_specs.len()) as u64;
        let end = (self.state.step + im.refresh_every).min(im.steps);
        while self.state.step < end {
            let stats = self.learn(&mut replay, None, Some((im.margin_weight, im.margin)));
            self.state.agreement = stats.agreement as f64;
            self.log(1, &stats)?;
            progress.step(
                self.state.step,
                self.total_steps(),
                &format!(
                    "imitation loss {:.3} agree {:.2} eval {:.2}",
                    stats.loss, stats.agreement, self.state.eval_solved
                ),
            );
        }
        self.state.rounds += 1;
        self.checkpoint(None)
    }

    /// One learner step on a batch from `replay` and, when given, a `demo_fraction` share
    /// from the demonstrations (which alone get the margin loss then); new priorities go back
    /// to the buffer each sample came from.
    fn learn(
        &mut self,
        replay: &mut Replay,
        demos: Option<&mut Replay>,
        margin: Option<(f32, f32)>,
    ) -> StepStats {
        let size = self.config.learner.batch_size;
        let beta = self.config.learner.priority_beta;
        let from_demos = demos.as_ref().map_or(0, |_| {
            ((size as f64 * self.config.dqn.demo_fraction).round() as usize).min(size - 1)
        });
        let mut rng = stream(self.config.seed, "train.sample", self.state.step);
        let mut batch = replay.sample(size - from_demos, beta, &mut rng);
        let own = batch.transitions.len();
        let mut expert = Vec::new();
        let demo_batch = demos.as_ref().map(|d| {
            let mut rng = stream(self.config.seed, "train.demo", self.state.step);
            d.sample(from_demos, beta, &mut rng)
        });
        if let Some(d) = &demo_batch {
            batch.transitions.extend(d.transitions.iter().cloned());
            batch.weights.extend(&d.weights);
            expert = (0..batch.transitions.len()).map(|i| i >= own).collect();
        }
        let (stats, errors) =
            self.learner
                .train_step(&batch.transitions, &batch.weights, margin, &expert);
        replay.update_priorities(&batch.slots, &errors[..own]);
        if let (Some(demos), Some(d)) = (demos, &demo_batch) {
            demos.update_priorities(&d.slots, &errors[own..]);
        }
        self.state.step = self.learner.step;
        self.state.samples += batch.transitions.len() as u64;
        self.state.loss = stats.loss as f64;
        stats
    }

    /// The DQN stage, in rounds. Every actor is a thread with its own ECS world; each round
    /// every actor plays one curriculum episode (ε_i) with the weights published at the
    /// round's start, while the learner trains on the rounds before. Episodes come back over a
    /// crossbeam channel and enter the replay in actor order; the learner trains
    /// `replay_ratio` steps per added transition. The run is therefore the same for any
    /// thread timing, and a checkpoint (replay, published weights, curriculum, window) taken
    /// between rounds resumes it exactly.
    fn dqn(&mut self, limit: u64, progress: &dyn Progress) -> Result<(), TrainError> {
        let cfg = self.config.clone();
        let dqn = &cfg.dqn;
        let ckpt = self.files.checkpoint();
        let resumed = self.state.dqn_rounds > 0;
        let (mut replay, mut published) = if resumed {
            let file = ckpt.join(ACTOR_WEIGHTS);
            (
                Replay::load(&ckpt.join(REPLAY_FILE))?,
                DccWeights::load(&file, cfg.fov)?,
            )
        } else {
            (
                Replay::new(dqn.buffer_capacity, cfg.learner.priority_alpha),
                self.learner.weights(),
            )
        };
        let mut demos = match (dqn.demonstrations, resumed) {
            (0, _) => None,
            (_, true) => Some(Replay::load(&ckpt.join(DEMOS_FILE))?),
            (count, false) => Some(self.demonstrations(count, progress)?),
        };
        let demo_margin = demos
            .is_some()
            .then_some((cfg.imitation.margin_weight, cfg.imitation.margin));
        let starts = dqn.learning_starts.max(cfg.learner.batch_size) as u64;
        let stage_start = cfg.imitation.steps;
        // Learner steps due once the replay holds what the rounds so far added.
        let due = |replay: &Replay| -> u64 {
            let added = replay.added();
            if added < starts {
                return stage_start;
            }
            stage_start + (dqn.replay_ratio * (added - starts) as f64).floor() as u64
        };
        struct Job {
            spec: Result<EpisodeSpec, crate::episodes::EpisodeError>,
            network: Arc<DccNetwork>,
        }
        type Played = (usize, Result<Episode, crate::episodes::EpisodeError>);
        let (result_tx, result_rx) = channel::unbounded::<Played>();
        std::thread::scope(|s| -> Result<(), TrainError> {
            let jobs: Vec<channel::Sender<Job>> = (0..dqn.actors)
                .map(|actor| {
                    let (tx, rx) = channel::bounded::<Job>(1);
                    let result_tx = result_tx.clone();
                    let cfg = &cfg;
                    s.spawn(move || {
                        let epsilon = cfg.dqn.epsilon(actor) as f32;
                        for job in rx {
                            let ep = job.spec.and_then(|spec| {
                                play_episode(
                                    &job.network,
                                    &spec,
                                    Driver::Network { epsilon },
                                    Recorded::AgentZero,
                                    cfg.learner.team_limit,
                                )
                            });
                            if result_tx.send((actor, ep)).is_err() {
                                break;
                            }
                        }
                    });
                    tx
                })
                .collect();
            drop(result_tx);
            let dispatch = |round: u64, weights: &DccWeights, curriculum: &Curriculum| {
                let network = Arc::new(DccNetwork::new(weights).expect("valid weights"));
                for (actor, tx) in jobs.iter().enumerate() {
                    let id = (actor as u64) << 40 | round;
                    let spec = draw_episode(
                        curriculum,
                        cfg.seed ^ 0xd9,
                        id,
                        cfg.fov,
                        cfg.max_episode_steps,
                    );
                    tx.send(Job {
                        spec,
                        network: network.clone(),
                    })
                    .expect("actor threads live until the stage ends");
                }
            };
            dispatch(self.state.dqn_rounds, &published, &self.state.curriculum);
            let outcome = (|| -> Result<(), TrainError> {
                loop {
                    let goal = due(&replay).min(limit);
                    while self.state.step < goal {
                        let stats = self.learn(&mut replay, demos.as_mut(), demo_margin);
                        self.log(2, &stats)?;
                        let (fa, fs) = self.state.curriculum.frontier();
                        progress.step(
                            self.state.step,
                            self.total_steps(),
                            &format!(
                                "dqn round {} loss {:.3} solved {:.2} frontier {fa}x{fs}",
                                self.state.dqn_rounds, stats.loss, self.state.eval_solved
                            ),
                        );
                    }
                    if self.state.step >= limit {
                        return Ok(());
                    }
                    // Take in the round in flight, in actor order.
                    let mut played: Vec<Option<Result<Episode, _>>> =
                        (0..dqn.actors).map(|_| None).collect();
                    for _ in 0..dqn.actors {
                        let (actor, ep) = result_rx.recv().expect("actors answer every job");
                        played[actor] = Some(ep);
                    }
                    for ep in played {
                        let ep = ep.expect("one episode per actor")?;
                        self.state.episodes += 1;
                        self.state.curriculum.record(ep.setting, ep.solved);
                        self.state.solved_window.push_back(ep.solved);
                        if self.state.solved_window.len() > 100 {
                            self.state.solved_window.pop_front();
                        }
                        self.state.transitions += add_episode(&mut replay, ep, &cfg.learner);
                    }
                    let w = &self.state.solved_window;
                    self.state.eval_solved =
                        w.iter().filter(|&&s| s).count() as f64 / w.len().max(1) as f64;
                    self.state.dqn_rounds += 1;
                    published = self.learner.weights();
                    dispatch(self.state.dqn_rounds, &published, &self.state.curriculum);
                    if replay.added() < starts {
                        progress.step(
                            self.state.step,
                            self.total_steps(),
                            &format!("dqn: filling the replay {}/{starts}", replay.added()),
                        );
                    }
                    if self.state.step / cfg.checkpoint_every
                        > self.state.checkpoint_step / cfg.checkpoint_every
                    {
                        self.checkpoint(Some(DqnCheckpoint {
                            replay: &replay,
                            demos: demos.as_ref(),
                            published: &published,
                        }))?;
                    }
                }
            })();
            // Actors finish the episode in hand and stop once their job channels close.
            drop(jobs);
            outcome
        })?;
        self.checkpoint(Some(DqnCheckpoint {
            replay: &replay,
            demos: demos.as_ref(),
            published: &published,
        }))
    }

    /// DQfD's demonstrations for the DQN stage: `count` LaCAM episodes over the imitation range
    /// with the current network's states and masks, every agent of every tick.
    fn demonstrations(
        &mut self,
        count: usize,
        progress: &dyn Progress,
    ) -> Result<Replay, TrainError> {
        let cfg = self.config.clone();
        let curriculum = imitation_curriculum(&cfg);
        let specs = (0..count as u64)
            .map(|e| {
                draw_episode(
                    &curriculum,
                    cfg.seed ^ 0xde30,
                    e,
                    cfg.fov,
                    cfg.max_episode_steps,
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        progress.step(
            self.state.step,
            self.total_steps(),
            &format!("dqn: {count} LaCAM demonstrations"),
        );
        let network = self.learner.runtime();
        let iterations = cfg.imitation.lacam_iterations;
        let played = self.play_all(
            &network,
            &specs,
            |_| Driver::Expert { iterations },
            Recorded::All,
        )?;
        self.state.episodes += played.len() as u64;
        let (demos, added) = replay_of(played, &cfg.learner);
        self.state.transitions += added;
        Ok(demos)
    }

    fn log(&mut self, stage: u8, s: &StepStats) -> Result<(), TrainError> {
        if !(self.state.step.is_multiple_of(10) || self.state.step == 1) {
            return Ok(());
        }
        let c = &self.state.curriculum;
        let (fa, fs) = c.frontier();
        let line = format!(
            "{},{},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:e},{:.4},{:.4},{},{},{},{},{},{:.1}\n",
            self.state.step,
            stage,
            s.loss,
            s.td_loss,
            s.margin_loss,
            s.grad_norm,
            s.mean_q,
            s.agreement,
            self.config.learner.lr_at(self.state.step),
            self.state.eval_solved,
            c.mean_pass_rate(),
            c.stage(),
            fa,
            fs,
            self.state.episodes,
            self.state.samples,
            self.wall()
        );
        let file = self.files.log();
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&file)
            .map_err(io_err(&file))?;
        f.write_all(line.as_bytes()).map_err(io_err(&file))
    }

    /// Writes weights, target, optimizer and state — in the DQN stage also the replay and the
    /// weights the round in flight plays with — into `checkpoint.tmp/`, then swaps it in.
    pub fn checkpoint(&mut self, dqn: Option<DqnCheckpoint>) -> Result<(), TrainError> {
        self.state.wall_s = self.wall();
        self.state.checkpoint_step = self.state.step;
        let dir = self.files.checkpoint();
        let tmp = self.files.dir.join("checkpoint.tmp");
        let old = self.files.dir.join("checkpoint.old");
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        self.learner
            .weights()
            .save(&tmp.join("weights.safetensors"))?;
        self.learner
            .target_weights()
            .save(&tmp.join("target.safetensors"))?;
        self.learner.save_optimizer(&tmp.join("optimizer"))?;
        if let Some(dqn) = dqn {
            dqn.replay.save(&tmp.join(REPLAY_FILE))?;
            if let Some(demos) = dqn.demos {
                demos.save(&tmp.join(DEMOS_FILE))?;
            }
            dqn.published.save(&tmp.join(ACTOR_WEIGHTS))?;
        }
        let state = serde_json::to_string_pretty(&self.state).expect("state serialises");
        panofleet_engine::io::write_bytes_atomic(&tmp.join("state.json"), state.as_bytes())
            .map_err(io_err(&tmp))?;
        let _ = std::fs::remove_dir_all(&old);
        if dir.exists() {
            std::fs::rename(&dir, &old).map_err(io_err(&dir))?;
        }
        std::fs::rename(&tmp, &dir).map_err(io_err(&dir))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    }

    /// Writes the final weights and the training record.
    fn finish(&mut self) -> Result<(), TrainError> {
        self.state.wall_s = self.wall();
        self.learner.weights().save(&self.files.weights())?;
        let record = TrainingRecord {
            fov: self.config.fov,
            steps: self.state.step,
            imitation_steps: self.config.imitation.steps.min(self.state.step),
            dqn_steps: self.state.step.saturating_sub(self.config.imitation.steps),
            samples: self.state.samples,
            transitions: self.state.transitions,
            episodes: self.state.episodes,
            wall_s: self.state.wall_s,
            final_loss: self.state.loss,
            final_agreement: self.state.agreement,
            final_eval_solved: self.state.eval_solved,
            curriculum_stage: self.state.curriculum.stage(),
            curriculum_frontier: self.state.curriculum.frontier(),
        };
        let text = serde_json::to_string_pretty(&record).expect("record serialises");
        panofleet_engine::io::write_bytes_atomic(&self.files.record(), text.as_bytes())
            .map_err(io_err(&self.files.record()))
    }
}

/// The short record shipped beside a weight file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainingRecord {
    /// Window side.
    pub fov: Fov,
    /// Learner steps.
    pub steps: u64,
    /// Of which imitation.
    pub imitation_steps: u64,
    /// Of which DQN.
    pub dqn_steps: u64,
    /// Samples learned from (Σ batch sizes).
    pub samples: u64,
    /// Agent-ticks recorded.
    pub transitions: u64,
    /// Episodes played.
    pub episodes: u64,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// Last loss.
    pub final_loss: f64,
    /// Last imitation agreement with LaCAM (fraction of samples).
    pub final_agreement: f64,
    /// Last greedy solved rate (imitation: evaluation instances; DQN: actors' last 100).
    pub final_eval_solved: f64,
    /// Curriculum settings passed.
    pub curriculum_stage: usize,
    /// Largest open (agents, side).
    pub curriculum_frontier: (usize, u32),
}

/// Adds every recorded agent's ticks of `episode` to `replay`; returns the agent-ticks added.
fn add_episode(replay: &mut Replay, episode: Episode, learner: &LearnerConfig) -> u64 {
    let mut added = 0;
    for steps in episode.steps {
        added += steps.len() as u64;
        let terminal = episode.solved;
        replay.add_sequence(Sequence { steps, terminal }, learner.n_steps, learner.gamma);
    }
    added
}

/// A buffer sized to hold exactly `episodes` (an imitation round, the demonstrations), and
/// the agent-ticks in it.
fn replay_of(episodes: Vec<Episode>, learner: &LearnerConfig) -> (Replay, u64) {
    let total: usize = episodes
        .iter()
        .map(|e| e.steps.iter().map(Vec::len).sum::<usize>())
        .sum();
    let mut replay = Replay::new(total.max(1), learner.priority_alpha);
    let added = episodes
        .into_iter()
        .map(|ep| add_episode(&mut replay, ep, learner))
        .sum();
    (replay, added)
}

/// Whether `config` may resume the run at `state`: the same config, or one whose stages are
/// longer where the run has not yet left them — an imitation stage extended while the run is
/// still in it (rounds are the same whatever the stage's length), or a longer DQN stage. The
/// continued run is then the run that config would have made from the start.
fn extends(state: &RunState, config: &TrainConfig) -> bool {
    let old = &state.config;
    let mut same = config.clone();
    same.imitation.steps = old.imitation.steps;
    same.dqn.steps = old.dqn.steps;
    if same != *old {
        return false;
    }
    let imitation_ok = config.imitation.steps == old.imitation.steps
        || (config.imitation.steps > old.imitation.steps && state.step <= old.imitation.steps);
    let dqn_ok = config.dqn.steps >= old.dqn.steps || state.step <= config.imitation.steps;
    imitation_ok && dqn_ok
}

/// Drops log rows after `step` (a resumed run rewrites them).
fn trim_log(file: &Path, step: u64) -> Result<(), TrainError> {
    let Ok(text) = std::fs::read_to_string(file) else {
        return panofleet_engine::io::write_bytes_atomic(
            file,
            format!("{LOG_HEADER}\n").as_bytes(),
        )
        .map_err(io_err(file));
    };
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let keep = i == 0
            || line
                .split(',')
                .next()
                .and_then(|s| s.parse::<u64>().ok())
                .is_some_and(|s| s <= step);
        if keep {
            out.push_str(line);
            out.push('\n');
        }
    }
    panofleet_engine::io::write_bytes_atomic(file, out.as_bytes()).map_err(io_err(file))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny(out: &str) -> TrainConfig {
        let mut c = TrainConfig {
            fov: Fov::new(3).unwrap(),
            out: out.into(),
            learner_threads: 2,
            max_episode_steps: 40,
            ..Default::default()
        };
        c.imitation.steps = 4;
        c.imitation.refresh_every = 2;
        c.imitation.episodes_per_round = 2;
        c.imitation.max_agents = 3;
        c.imitation.max_size = 10;
        c.dqn.steps = 3;
        c.dqn.actors = 1;
        c.dqn.buffer_capacity = 64;
        c.dqn.learning_starts = 8;
        c.learner.batch_size = 4;
        c.learner.target_update = 2;
        c
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("panofleet-train-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_resumed_imitation_run_ends_with_the_same_weights_as_an_uninterrupted_one() {
        let mut c = tiny("x");
        c.dqn.steps = 0;
        let a = dir("straight");
        let mut t = Trainer::new(c.clone(), &a, None).unwrap();
        t.run(&Silent).unwrap();
        let straight =
            DccWeights::load(&a.join("weights.safetensors"), Fov::new(3).unwrap()).unwrap();

        let b = dir("resumed");
        let mut t = Trainer::new(c.clone(), &b, None).unwrap();
        t.run_until(2, &Silent).unwrap();
        assert_eq!(t.state().step, 2);
        drop(t);
        let mut t = Trainer::new(c.clone(), &b, None).unwrap();
        assert_eq!(t.state().step, 2, "resumes from the checkpoint");
        t.run(&Silent).unwrap();
        let resumed =
            DccWeights::load(&b.join("weights.safetensors"), Fov::new(3).unwrap()).unwrap();
        assert_eq!(straight.tensors(), resumed.tensors());
        let log = std::fs::read_to_string(b.join("log.csv")).unwrap();
        assert!(log.starts_with("step,stage,loss"));
        let record: TrainingRecord =
            serde_json::from_str(&std::fs::read_to_string(b.join("record.json")).unwrap()).unwrap();
        assert_eq!(record.steps, 4);
        assert_eq!(record.samples, 16);
        let _ = std::fs::remove_dir_all(&a);
        let _ = std::fs::remove_dir_all(&b);
    }

    #[test]
    fn a_resumed_dqn_run_with_burn_in_ends_exactly_as_an_uninterrupted_one() {
        let mut c = tiny("x");
        c.imitation.steps = 2;
        c.dqn.steps = 8;
        c.dqn.actors = 2;
        c.dqn.replay_ratio = 0.1;
        c.dqn.demonstrations = 2;
        c.learner.burn_in = 3;
        c.checkpoint_every = 1;
        let a = dir("dqn-straight");
        let mut t = Trainer::new(c.clone(), &a, None).unwrap();
        t.run(&Silent).unwrap();
        let straight_state = t.state().clone();
        let straight =
            DccWeights::load(&a.join("weights.safetensors"), Fov::new(3).unwrap()).unwrap();

        let b = dir("dqn-resumed");
        let mut t = Trainer::new(c.clone(), &b, None).unwrap();
        t.run_to(5, &Silent).unwrap();
        assert_eq!(t.state().step, 5);
        assert!(t.state().dqn_rounds >= 1);
        assert!(b.join("checkpoint").join(REPLAY_FILE).exists());
        assert!(b.join("checkpoint").join(DEMOS_FILE).exists());
        drop(t);
        let mut t = Trainer::new(c, &b, None).unwrap();
        assert_eq!(t.state().step, 5, "resumes from the checkpoint");
        t.run(&Silent).unwrap();
        let resumed =
            DccWeights::load(&b.join("weights.safetensors"), Fov::new(3).unwrap()).unwrap();
        assert_eq!(straight.tensors(), resumed.tensors());
        let s = t.state();
        assert_eq!(
            (s.episodes, s.transitions, s.samples, s.dqn_rounds),
            (
                straight_state.episodes,
                straight_state.transitions,
                straight_state.samples,
                straight_state.dqn_rounds
            )
        );
        assert_eq!(s.curriculum, straight_state.curriculum);
        assert_eq!(s.solved_window, straight_state.solved_window);
        let _ = std::fs::remove_dir_all(&a);
        let _ = std::fs::remove_dir_all(&b);
    }

    #[test]
    fn an_imitation_stage_extended_on_resume_ends_as_the_longer_run_would() {
        let mut c = tiny("x");
        c.dqn.steps = 0;
        let mut long = c.clone();
        long.imitation.steps = 6;
        let a = dir("long");
        Trainer::new(long.clone(), &a, None)
            .unwrap()
            .run(&Silent)
            .unwrap();
        let b = dir("extended");
        Trainer::new(c.clone(), &b, None)
            .unwrap()
            .run(&Silent)
            .unwrap();
        let mut t = Trainer::new(long.clone(), &b, None).expect("a longer stage resumes");
        assert_eq!(t.state().step, 4);
        t.run(&Silent).unwrap();
        let x = DccWeights::load(&a.join("weights.safetensors"), Fov::new(3).unwrap()).unwrap();
        let y = DccWeights::load(&b.join("weights.safetensors"), Fov::new(3).unwrap()).unwrap();
        assert_eq!(x.tensors(), y.tensors());
        // Shortening is not extending, and nor is any other change.
        let mut other = long.clone();
        other.learner.lr = 1.0;
        assert!(Trainer::new(other, &b, None).is_err());
        let _ = std::fs::remove_dir_all(&a);
        let _ = std::fs::remove_dir_all(&b);
    }

    #[test]
    fn a_damaged_replay_in_a_checkpoint_is_refused_with_the_file_named() {
        let mut c = tiny("x");
        c.imitation.steps = 0;
        c.dqn.steps = 2;
        let d = dir("dqn-damaged");
        let mut t = Trainer::new(c.clone(), &d, None).unwrap();
        t.run_to(1, &Silent).unwrap();
        drop(t);
        let file = d.join("checkpoint").join(REPLAY_FILE);
        let mut bytes = std::fs::read(&file).unwrap();
        bytes.truncate(bytes.len() / 2);
        std::fs::write(&file, bytes).unwrap();
        let mut t = Trainer::new(c, &d, None).unwrap();
        let e = t.run(&Silent).unwrap_err().to_string();
        assert!(
            e.contains("replay.bin") && e.contains("delete the checkpoint"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_dqn_stage_trains_from_actor_episodes_and_refuses_another_config_on_resume() {
        let mut c = tiny("x");
        c.imitation.steps = 0;
        let d = dir("dqn");
        let mut t = Trainer::new(c.clone(), &d, None).unwrap();
        t.run(&Silent).unwrap();
        assert_eq!(t.state().step, 3);
        assert!(t.state().episodes >= 1);
        drop(t);
        c.seed = 1;
        let e = Trainer::new(c, &d, None)
            .err()
            .expect("another config is refused");
        assert!(e.to_string().contains("another config"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
