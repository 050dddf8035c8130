//! The learner (thesis eq. 2.5; DQfD for the imitation stage): the online burn model with Adam
//! (learning rate halved on schedule) and a global gradient-norm clip, the target network as a
//! periodically copied runtime network (plugins/dcc) evaluated on the stored team at t + n, the
//! importance-weighted MSE between Q(s_t, a_t) and R_t = Σ γ^k r_{t+k} + γ^n max_a Q̄(s_{t+n}, a),
//! and optionally the large-margin loss max_a [Q(s, a) + l(a_E, a)] − Q(s, a_E).

use std::path::Path;
use std::sync::Arc;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use panofleet_dcc::DccWeights;
use panofleet_dcc::architecture::{ACTIONS, HIDDEN};
use panofleet_dcc::network::{DccBuffers, DccNetwork, StepInput};
use panofleet_engine::grid::{Action, Cell};
use panofleet_engine::resources::Parallelism;
use panofleet_systems::communication::CommunicationScope;

use crate::config::LearnerConfig;
use crate::model::{DccModel, TeamBatch};
use crate::replay::Transition;
use crate::team::{NO_ACTION, TeamStep, from_bf16};

/// A learner state that cannot be saved or restored.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// The optimizer state file.
    #[error("{file}: optimizer state: {message}; delete the checkpoint folder to start afresh")]
    Optimizer {
        /// The file.
        file: String,
        /// What went wrong.
        message: String,
    },
}

/// What one learner step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    /// Total loss.
    pub loss: f32,
    /// TD part (importance-weighted MSE).
    pub td_loss: f32,
    /// Large-margin part (0 without imitation).
    pub margin_loss: f32,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
    /// Mean Q(s, a) of the batch.
    pub mean_q: f32,
    /// Fraction of samples whose greedy action is the expert's (imitation accuracy).
    pub agreement: f32,
}

/// Online model, optimizer and target network.
pub struct Learner {
    /// The online network.
    pub model: DccModel,
    optim: ModuleOptimizer,
    target: Arc<DccNetwork>,
    target_weights: DccWeights,
    device: Device,
    config: LearnerConfig,
    /// Learner steps taken.
    pub step: u64,
}

/// Q-values of member 0 of `step` under a runtime network, with the stored pairs.
pub fn runtime_q(
    network: &DccNetwork,
    step: &TeamStep,
    buffers: &mut DccBuffers,
) -> [f32; ACTIONS] {
    let m = step.members();
    let obs: Vec<f32> = step.observations.iter().map(|&v| v as f32).collect();
    let hidden: Vec<f32> = step.hidden.iter().map(|&v| from_bf16(v)).collect();
    let last: Vec<Option<Action>> = step
        .last_actions
        .iter()
        .map(|&a| {
            (a != NO_ACTION)
                .then(|| Action::from_index(a as usize))
                .flatten()
        })
        .collect();
    let positions: Vec<Cell> = step
        .offsets
        .iter()
        .map(|&(r, c)| Cell::new(r as i32, c as i32))
        .collect();
    let offsets = vec![0u32; m + 1];
    let input = StepInput {
        observations: &obs,
        positions: &positions,
        neighbour_offsets: &offsets,
        neighbours: &[],
        last_actions: &last,
        hidden: &hidden,
    };
    debug_assert_eq!(hidden.len(), m * HIDDEN);
    network.select_requests(
        &input,
        CommunicationScope::Broadcast,
        &Parallelism::serial(),
        buffers,
    );
    buffers.pairs.clear();
    buffers
        .pairs
        .extend(step.pairs.iter().map(|&(i, j)| (i as u32, j as u32)));
    network.communicate(&positions, buffers);
    network.q_values(buffers);
    let mut q = [0.0; ACTIONS];
    q.copy_from_slice(&buffers.q[..ACTIONS]);
    q
}

impl Learner {
    /// A learner starting from `weights`; the target network starts as a copy.
    pub fn new(weights: &DccWeights, config: LearnerConfig, device: Device) -> Self {
        let model = DccModel::from_weights(weights, &device);
        Self {
            model,
            optim: AdamConfig::new().init(),
            target: Arc::new(DccNetwork::new(weights).expect("valid weights")),
            target_weights: weights.clone(),
            device,
            config,
            step: 0,
        }
    }

    /// The current online weights.
    pub fn weights(&self) -> DccWeights {
        self.model.to_weights()
    }

    /// The online network as a runtime network (for actors).
    pub fn runtime(&self) -> Arc<DccNetwork> {
        Arc::new(DccNetwork::new(&self.weights()).expect("valid weights"))
    }

    /// Replaces the target network with the target weights given (restoring a checkpoint).
    pub fn set_target(&mut self, weights: &DccWeights) {
        self.target = Arc::new(DccNetwork::new(weights).expect("valid weights"));
        self.target_weights = weights.clone();
    }

    /// The target network's weights.
    pub fn target_weights(&self) -> &DccWeights {
        &self.target_weights
    }

    /// Copies the online network into the target network.
    pub fn update_target(&mut self) {
        let w = self.weights();
        self.set_target(&w);
    }

    /// The n-step targets R_t of the transitions.
    pub fn targets(&self, transitions: &[Transition]) -> Vec<f32> {
        let mut buffers = DccBuffers::default();
        transitions
            .iter()
            .map(|t| {
                let boot = t.next_state(self.config.n_steps).map_or(0.0, |next| {
                    let q = runtime_q(&self.target, next, &mut buffers);
                    q.iter().copied().fold(f32::NEG_INFINITY, f32::max)
                });
                t.reward + t.discount * boot
            })
            .collect()
    }

    /// One gradient step on a batch; `weights` are the importance weights; `margin` = (λ, l)
    /// adds the large-margin loss towards each state's expert action. Returns the statistics
    /// and the TD errors (for new priorities).
    pub fn train_step(
        &mut self,
        transitions: &[Transition],
        weights: &[f32],
        margin: Option<(f32, f32)>,
    ) -> (StepStats, Vec<f32>) {
        let b = transitions.len();
        let targets = self.targets(transitions);
        let states: Vec<&TeamStep> = transitions.iter().map(|t| t.state()).collect();
        let batch = TeamBatch::new(&states, self.model.fov(), &self.device);
        let q = self.model.forward_agent(&batch);
        let mut taken = vec![0f32; b * ACTIONS];
        let mut expert = vec![0f32; b * ACTIONS];
        let mut margins = vec![0f32; b * ACTIONS];
        for (i, s) in states.iter().enumerate() {
            taken[i * ACTIONS + s.action as usize] = 1.0;
            expert[i * ACTIONS + s.expert as usize] = 1.0;
            for a in 0..ACTIONS {
                if a != s.expert as usize {
                    margins[i * ACTIONS + a] = margin.map_or(0.0, |m| m.1);
                }
            }
        }
        let tensor = |v: Vec<f32>, shape: [usize; 2]| -> Tensor<2> {
            Tensor::from_data(TensorData::new(v, shape), &self.device)
        };
        let taken = tensor(taken, [b, ACTIONS]);
        let q_taken = (q.clone() * taken).sum_dim(1).reshape([b]);
        let target_t: Tensor<1> =
            Tensor::from_data(TensorData::new(targets.clone(), [b]), &self.device);
        let weight_t: Tensor<1> =
            Tensor::from_data(TensorData::new(weights.to_vec(), [b]), &self.device);
        let diff = q_taken.clone() - target_t;
        let td_loss = (diff.clone().powf_scalar(2.0) * weight_t.clone()).mean();
        let mut loss = td_loss.clone();
        let mut margin_value = 0.0;
        if let Some((lambda, _)) = margin {
            let expert_t = tensor(expert, [b, ACTIONS]);
            let q_expert = (q.clone() * expert_t).sum_dim(1).reshape([b]);
            let best = (q.clone() + tensor(margins, [b, ACTIONS]))
                .max_dim(1)
                .reshape([b]);
            let margin_loss = ((best - q_expert) * weight_t).mean();
            margin_value = scalar(&margin_loss);
            loss = loss + margin_loss * lambda;
        }
        let q_data = q.clone().detach().into_data();
        let q_values = q_data.as_slice::<f32>().expect("f32").to_vec();
        let agreement = states
            .iter()
            .enumerate()
            .filter(|(i, s)| {
                let row = &q_values[i * ACTIONS..(i + 1) * ACTIONS];
                panofleet_systems::inference::argmax(row) == s.expert as usize
            })
            .count() as f32
            / b as f32;
        let errors: Vec<f32> = diff
            .detach()
            .into_data()
            .as_slice::<f32>()
            .expect("f32")
            .to_vec();
        let stats_loss = scalar(&loss);
        let td_value = scalar(&td_loss);
        let mean_q = scalar(&q_taken.detach().mean());
        let mut grads = GradientsParams::from_grads(loss.backward(), &self.model);
        let grad_norm = self.clip(&mut grads);
        let lr = self.config.lr_at(self.step);
        self.model = self.optim.step(lr, self.model.clone(), grads);
        self.step += 1;
        if self.step.is_multiple_of(self.config.target_update) {
            self.update_target();
        }
        (
            StepStats {
                loss: stats_loss,
                td_loss: td_value,
                margin_loss: margin_value,
                grad_norm,
                mean_q,
                agreement,
            },
            errors,
        )
    }

    /// Scales all gradients so that their global L2 norm is at most the clip (as PyTorch's
    /// `clip_grad_norm_`); returns the norm before clipping.
    fn clip(&self, grads: &mut GradientsParams) -> f32 {
        let mut total = 0.0f64;
        for p in &self.model.params {
            if let Some(g) = grads.get::<1>(p.id) {
                total += scalar(&g.powf_scalar(2.0).sum()) as f64;
            }
        }
        let norm = total.sqrt() as f32;
        let clip = self.config.grad_norm_clip;
        if norm > clip && norm.is_finite() {
            let scale = clip / (norm + 1e-6);
            for p in &self.model.params {
                if let Some(g) = grads.remove::<1>(p.id) {
                    grads.register::<1>(p.id, g * scale);
                }
            }
        }
        norm
    }

    /// Saves the optimizer state (Adam moments) to `file`.
    pub fn save_optimizer(&self, file: &Path) -> Result<(), LearnerError> {
        self.optim.save(file).map_err(|e| LearnerError::Optimizer {
            file: file.display().to_string(),
            message: format!("{e:?}"),
        })
    }

    /// Restores the optimizer state from `file`.
    pub fn load_optimizer(&mut self, file: &Path) -> Result<(), LearnerError> {
        let optim = std::mem::replace(&mut self.optim, AdamConfig::new().init());
        self.optim = optim.load(file).map_err(|e| LearnerError::Optimizer {
            file: file.display().to_string(),
            message: format!("{e:?}"),
        })?;
        Ok(())
    }
}

fn scalar<const D: usize>(t: &Tensor<D>) -> f32 {
    let data = t.clone().detach().into_data();
    data.as_slice::<f32>().expect("f32")[0]
}
