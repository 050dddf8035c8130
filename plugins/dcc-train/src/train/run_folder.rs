//! A training run's folder: the CSV log, the checkpoint (weights, target, optimizer, state,
//! the DQN stage's replay) swapped in atomically, the final weights and the training record,
//! and the rule for which config may resume a run.

use std::io::Write;
use std::path::{Path, PathBuf};

use panofleet_engine::fov::Fov;
use serde::{Deserialize, Serialize};

use super::dqn::{ACTOR_WEIGHTS, DEMOS_FILE, DqnCheckpoint, REPLAY_FILE};
use super::{TrainError, Trainer};
use crate::config::TrainConfig;
use crate::curriculum::Curriculum;
use crate::learner::StepStats;

pub(super) fn io_err(file: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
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
    pub(super) fn checkpoint(&self) -> PathBuf {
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

pub(super) const LOG_HEADER: &str = "step,stage,loss,td_loss,margin_loss,grad_norm,mean_q,agreement,lr,eval_solved,pass_rate,curriculum_stage,frontier_agents,frontier_size,episodes,samples,wall_s";

impl Trainer {
    pub(super) fn log(&mut self, stage: u8, s: &StepStats) -> Result<(), TrainError> {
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
    pub(super) fn finish(&mut self) -> Result<(), TrainError> {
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

/// Whether `config` may resume the run at `state`: the same config, or one whose stages are
/// longer where the run has not yet left them — an imitation stage extended while the run is
/// still in it (rounds are the same whatever the stage's length), or a longer DQN stage. The
/// continued run is then the run that config would have made from the start.
pub(super) fn extends(state: &RunState, config: &TrainConfig) -> bool {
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
pub(super) fn trim_log(file: &Path, step: u64) -> Result<(), TrainError> {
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
