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

mod dqn;
mod imitation;
mod run_folder;

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use burn::tensor::Device;
use panofleet_dcc::DccWeights;
use panofleet_dcc::network::DccNetwork;
use panofleet_engine::rng::stream;

use crate::config::{LearnerConfig, TrainConfig};
use crate::curriculum::Curriculum;
use crate::episodes::{Driver, Episode, EpisodeSpec, Recorded, play_episode};
use crate::learner::{Learner, StepStats};
use crate::replay::{Replay, Sequence};

pub use dqn::DqnCheckpoint;
use imitation::imitation_curriculum;
use run_folder::{LOG_HEADER, extends, io_err, trim_log};
pub use run_folder::{RunFiles, RunState, TrainingRecord};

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
    /// Another run trains into the same folder.
    #[error(transparent)]
    Lock(#[from] panofleet_engine::io::LockError),
}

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
    /// The run folder's lock, held while the trainer lives: two trainings into one folder
    /// would overwrite each other's checkpoints and logs.
    _lock: panofleet_engine::io::FolderLock,
}

impl Trainer {
    /// A run for `config` into `out`; resumes from `out/checkpoint` when it exists.
    pub fn new(config: TrainConfig, out: &Path, init: Option<&Path>) -> Result<Self, TrainError> {
        std::fs::create_dir_all(out).map_err(io_err(out))?;
        let lock = panofleet_engine::io::FolderLock::acquire(out)?;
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
            _lock: lock,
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

#[cfg(test)]
mod tests {
    use super::dqn::{DEMOS_FILE, REPLAY_FILE};
    use super::*;
    use panofleet_engine::fov::Fov;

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
    fn a_second_training_into_one_folder_is_refused_while_the_first_runs() {
        let c = tiny("x");
        let d = dir("locked");
        let first = Trainer::new(c.clone(), &d, None).unwrap();
        let e = Trainer::new(c.clone(), &d, None).err().expect("refused");
        assert!(matches!(e, TrainError::Lock(_)), "{e}");
        assert!(e.to_string().contains("in use by another run"), "{e}");
        drop(first);
        assert!(
            Trainer::new(c, &d, None).is_ok(),
            "free once the first has ended"
        );
        let _ = std::fs::remove_dir_all(&d);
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
