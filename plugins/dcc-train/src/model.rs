//! The DCC network in burn 0.22 for training (thesis §2.4, eqs. 2.2–2.4): the same tensors
//! and the same arithmetic as the runtime in plugins/dcc (unpadded 3×3 convolutions with
//! LeakyReLU 0.2, GRU over [latent, last action], request and reply attention rounds over the
//! stored masks with LayerNorm, position embeddings and GRU updates, dueling head), batched
//! over teams of agents; converts to and from [`DccWeights`].

use burn::module::{Module, Param};
use burn::tensor::activation::{leaky_relu, sigmoid, softmax, tanh};
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Bool, Device, Tensor, TensorData};
use panofleet_dcc::DccWeights;
use panofleet_dcc::architecture::{
    ACTIONS, COMM_LAYERS, DccArchitecture, HEAD_DIM, HEADS, HIDDEN, LEAKY_SLOPE,
    OBSERVATION_CHANNELS, POSITION_EMBEDDING,
};
use panofleet_engine::fov::Fov;

use crate::team::{NO_ACTION, TeamStep, from_bf16};

/// LayerNorm ε (PyTorch's default, as the runtime).
const NORM_EPS: f64 = 1e-5;

/// The trainable network: every tensor of [`DccArchitecture::tensor_specs`] as a flat
/// parameter, reshaped where used.
#[derive(Module, Debug)]
pub struct DccModel {
    pub(crate) params: Vec<Param<Tensor<1>>>,
    #[module(skip)]
    names: Vec<String>,
    #[module(skip)]
    shapes: Vec<Vec<usize>>,
    #[module(skip)]
    fov: Fov,
}

/// A batch of teams as tensors: `samples × slots` members (slot 0 is the trained agent),
/// padded slots hold zeros and take part in no message.
#[derive(Clone, Debug)]
pub struct TeamBatch {
    /// Samples.
    pub samples: usize,
    /// Member slots per sample.
    pub slots: usize,
    /// `[samples·slots, 6, l, l]`.
    pub observations: Tensor<4>,
    /// `[samples·slots, 256]` GRU states entering the tick.
    pub hidden: Tensor<2>,
    /// `[samples·slots, 5]` one-hot previous actions (zeros at episode start).
    pub last_actions: Tensor<2>,
    /// `[samples·slots·slots, l²]` one-hot relative position of sender s as seen by receiver r.
    pub positions: Tensor<2>,
    /// The two rounds' masks: `[samples, slots(receiver), slots(sender), heads]`, true where
    /// sender does NOT talk to receiver.
    pub silent: [Tensor<4, Bool>; 2],
    /// `[samples, slots, 256]`, true where the member hears someone in that round.
    pub hears: [Tensor<3, Bool>; 2],
}

impl TeamBatch {
    /// Builds the tensors of `steps` on `device` for window side `fov`.
    pub fn new(steps: &[&TeamStep], fov: Fov, device: &Device) -> Self {
        let l = fov.side() as usize;
        let obs_len = fov.observation_len();
        let cells = fov.cells();
        let radius = fov.radius();
        let b = steps.len();
        let k = steps.iter().map(|s| s.members()).max().unwrap_or(1).max(1);
        let mut obs = vec![0f32; b * k * obs_len];
        let mut hidden = vec![0f32; b * k * HIDDEN];
        let mut last = vec![0f32; b * k * ACTIONS];
        let mut pos = vec![0f32; b * k * k * cells];
        let mut silent = [vec![true; b * k * k * HEADS], vec![true; b * k * k * HEADS]];
        let mut hears = [vec![false; b * k * HIDDEN], vec![false; b * k * HIDDEN]];
        for (s, step) in steps.iter().enumerate() {
            let m = step.members();
            for i in 0..m {
                let row = s * k + i;
                for (d, &v) in obs[row * obs_len..(row + 1) * obs_len]
                    .iter_mut()
                    .zip(&step.observations[i * obs_len..(i + 1) * obs_len])
                {
                    *d = v as f32;
                }
                for (d, &v) in hidden[row * HIDDEN..(row + 1) * HIDDEN]
                    .iter_mut()
                    .zip(&step.hidden[i * HIDDEN..(i + 1) * HIDDEN])
                {
                    *d = from_bf16(v);
                }
                let a = step.last_actions[i];
                if a != NO_ACTION {
                    last[row * ACTIONS + a as usize] = 1.0;
                }
                for j in 0..m {
                    let idx = step.position_index(i, j, radius);
                    pos[((s * k + i) * k + j) * cells + idx] = 1.0;
                }
            }
            for &(i, j) in &step.pairs {
                let (i, j) = (i as usize, j as usize);
                // Request round: i → j; reply round: j → i.
                for (round, (recv, send)) in [(j, i), (i, j)].into_iter().enumerate() {
                    let base = ((s * k + recv) * k + send) * HEADS;
                    silent[round][base..base + HEADS].fill(false);
                    let h = (s * k + recv) * HIDDEN;
                    hears[round][h..h + HIDDEN].fill(true);
                }
            }
        }
        let [silent0, silent1] = silent;
        let [hears0, hears1] = hears;
        Self {
            samples: b,
            slots: k,
            observations: Tensor::from_data(
                TensorData::new(obs, [b * k, OBSERVATION_CHANNELS, l, l]),
                device,
            ),
            hidden: Tensor::from_data(TensorData::new(hidden, [b * k, HIDDEN]), device),
            last_actions: Tensor::from_data(TensorData::new(last, [b * k, ACTIONS]), device),
            positions: Tensor::from_data(TensorData::new(pos, [b * k * k, cells]), device),
            silent: [
                Tensor::from_data(TensorData::new(silent0, [b, k, k, HEADS]), device),
                Tensor::from_data(TensorData::new(silent1, [b, k, k, HEADS]), device),
            ],
            hears: [
                Tensor::from_data(TensorData::new(hears0, [b, k, HIDDEN]), device),
                Tensor::from_data(TensorData::new(hears1, [b, k, HIDDEN]), device),
            ],
        }
    }
}

fn linear(x: Tensor<2>, w: Tensor<2>, b: Tensor<1>) -> Tensor<2> {
    x.matmul(w.transpose()) + b.unsqueeze::<2>()
}

fn gru(gi: Tensor<2>, gh: Tensor<2>, h: Tensor<2>) -> Tensor<2> {
    let gi = gi.chunk(3, 1);
    let gh = gh.chunk(3, 1);
    let r = sigmoid(gi[0].clone() + gh[0].clone());
    let z = sigmoid(gi[1].clone() + gh[1].clone());
    let n = tanh(gi[2].clone() + r * gh[2].clone());
    n.clone() + z * (h - n)
}

impl DccModel {
    /// The model holding `weights`, on `device`.
    pub fn from_weights(weights: &DccWeights, device: &Device) -> Self {
        let specs = weights.architecture().tensor_specs();
        let mut params = Vec::with_capacity(specs.len());
        let mut names = Vec::with_capacity(specs.len());
        let mut shapes = Vec::with_capacity(specs.len());
        for (name, shape) in specs {
            let values = weights
                .get(&name)
                .expect("weights hold every tensor")
                .to_vec();
            let len = values.len();
            let mut param = Param::from_data(TensorData::new(values, [len]), device);
            // Ids follow the tensor order, so optimizer state saved in a checkpoint finds its
            // parameters again in a rebuilt model.
            param.id = burn::module::ParamId::from(params.len() as u64 + 1);
            params.push(param);
            names.push(name);
            shapes.push(shape);
        }
        Self {
            params,
            names,
            shapes,
            fov: weights.architecture().fov,
        }
    }

    /// The current tensors as DCC weights (PyTorch state_dict names).
    pub fn to_weights(&self) -> DccWeights {
        let mut w = DccWeights::random(self.fov, 0);
        for (p, name) in self.params.iter().zip(&self.names) {
            let data = p.val().detach().into_data();
            let values = data.as_slice::<f32>().expect("f32 parameters");
            w.get_mut(name)
                .expect("same architecture")
                .copy_from_slice(values);
        }
        w
    }

    /// Window side.
    pub fn fov(&self) -> Fov {
        self.fov
    }

    /// Parameter count.
    pub fn parameters(&self) -> usize {
        self.shapes
            .iter()
            .map(|s| s.iter().product::<usize>())
            .sum()
    }

    fn flat(&self, name: &str) -> (Tensor<1>, &[usize]) {
        let i = self
            .names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("no tensor `{name}`"));
        (self.params[i].val(), &self.shapes[i])
    }

    fn t1(&self, name: &str) -> Tensor<1> {
        self.flat(name).0
    }

    fn t2(&self, name: &str) -> Tensor<2> {
        let (t, s) = self.flat(name);
        let s = [s[0], s[1]];
        t.reshape(s)
    }

    fn t4(&self, name: &str) -> Tensor<4> {
        let (t, s) = self.flat(name);
        let s = [s[0], s[1], s[2], s[3]];
        t.reshape(s)
    }

    fn lin(&self, x: Tensor<2>, prefix: &str) -> Tensor<2> {
        linear(
            x,
            self.t2(&format!("{prefix}.weight")),
            self.t1(&format!("{prefix}.bias")),
        )
    }

    /// Encoder: `[n, 6, l, l]` → `[n, 256]`.
    pub fn encode(&self, observations: Tensor<4>) -> Tensor<2> {
        let arch = DccArchitecture::for_fov(self.fov);
        let n = observations.dims()[0];
        let mut x = observations;
        for k in 0..arch.conv_channels.len() {
            let w = self.t4(&format!("obs_encoder.{}.weight", 2 * k));
            let b = self.t1(&format!("obs_encoder.{}.bias", 2 * k));
            x = conv2d(x, w, Some(b), ConvOptions::new([1, 1], [0, 0], [1, 1], 1));
            x = leaky_relu(x, LEAKY_SLOPE as f64);
        }
        x.reshape([n, HIDDEN])
    }

    fn layer_norm(&self, x: Tensor<3>, prefix: &str) -> Tensor<3> {
        let mean = x.clone().mean_dim(2);
        let centred = x - mean;
        let var = centred.clone().powf_scalar(2.0).mean_dim(2);
        let normed = centred / (var + NORM_EPS).sqrt();
        normed * self.t1(&format!("{prefix}.weight")).unsqueeze::<3>()
            + self.t1(&format!("{prefix}.bias")).unsqueeze::<3>()
    }

    /// One communication round over `[b, k, 256]` states.
    fn round(&self, layer: &str, h: Tensor<3>, batch: &TeamBatch, round: usize) -> Tensor<3> {
        let [b, k, _] = h.dims();
        let p = format!("comm.{layer}");
        let m = HEADS * HEAD_DIM;
        let normed = self
            .layer_norm(h.clone(), &format!("{p}.norm"))
            .reshape([b * k, HIDDEN]);
        let q = self
            .lin(normed.clone(), &format!("{p}.hidden_query"))
            .reshape([b, k, 1, HEADS, HEAD_DIM]);
        let emb = self.lin(batch.positions.clone(), &format!("{p}.position_embeddings"));
        let project = |name: &str| {
            let w = self.t2(&format!("{p}.{name}.weight"));
            let bias = self.t1(&format!("{p}.{name}.bias"));
            let from_hidden = normed
                .clone()
                .matmul(w.clone().narrow(1, 0, HIDDEN).transpose())
                .reshape([b, 1, k, m]);
            let from_position = linear(emb.clone(), w.narrow(1, HIDDEN, POSITION_EMBEDDING), bias)
                .reshape([b, k, k, m]);
            (from_hidden + from_position).reshape([b, k, k, HEADS, HEAD_DIM])
        };
        let keys = project("message_key");
        let values = project("message_value");
        let scores = (q * keys).sum_dim(4).reshape([b, k, k, HEADS]) / (HEAD_DIM as f64).sqrt();
        let scores = scores.mask_fill(batch.silent[round].clone(), -1e9);
        let weights = softmax(scores, 2).reshape([b, k, k, HEADS, 1]);
        let attended = (weights * values).sum_dim(2).reshape([b * k, m]);
        let aggregated = self.lin(attended, &format!("{p}.head_agg"));
        let h2 = h.clone().reshape([b * k, HIDDEN]);
        let gi = linear(
            aggregated,
            self.t2(&format!("{p}.update.weight_ih")),
            self.t1(&format!("{p}.update.bias_ih")),
        );
        let gh = linear(
            h2.clone(),
            self.t2(&format!("{p}.update.weight_hh")),
            self.t1(&format!("{p}.update.bias_hh")),
        );
        let updated = gru(gi, gh, h2).reshape([b, k, HIDDEN]);
        h.mask_where(batch.hears[round].clone(), updated)
    }

    /// Q-values of every member slot, `[samples·slots, 5]`: encoder, GRU, request round,
    /// reply round, dueling head (Q = V + A − mean A).
    pub fn forward(&self, batch: &TeamBatch) -> Tensor<2> {
        let (b, k) = (batch.samples, batch.slots);
        let latent = self.encode(batch.observations.clone());
        let x = Tensor::cat(vec![latent, batch.last_actions.clone()], 1);
        let gi = linear(
            x,
            self.t2("recurrent.weight_ih"),
            self.t1("recurrent.bias_ih"),
        );
        let gh = linear(
            batch.hidden.clone(),
            self.t2("recurrent.weight_hh"),
            self.t1("recurrent.bias_hh"),
        );
        let mut h = gru(gi, gh, batch.hidden.clone()).reshape([b, k, HIDDEN]);
        for (round, layer) in COMM_LAYERS.iter().enumerate() {
            h = self.round(layer, h, batch, round);
        }
        let h = h.reshape([b * k, HIDDEN]);
        let adv = self.lin(h.clone(), "adv");
        let state = self.lin(h, "state");
        (state + adv.clone()) - adv.mean_dim(1)
    }

    /// Q-values of slot 0 of each sample, `[samples, 5]`.
    pub fn forward_agent(&self, batch: &TeamBatch) -> Tensor<2> {
        let q = self
            .forward(batch)
            .reshape([batch.samples, batch.slots, ACTIONS]);
        q.narrow(1, 0, 1).reshape([batch.samples, ACTIONS])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learner::runtime_q;
    use crate::team::to_bf16;
    use panofleet_dcc::network::{DccBuffers, DccNetwork};
    use panofleet_engine::rng::stream;
    use rand::RngExt;

    /// A random team of `m` members in a window of side `fov` with some request pairs.
    fn random_step(fov: Fov, m: usize, seed: u64) -> TeamStep {
        let mut rng = stream(seed, "test.team", 0);
        let r = fov.radius();
        let mut offsets = vec![(0i8, 0i8)];
        while offsets.len() < m {
            let o = (
                rng.random_range(-r..=r) as i8,
                rng.random_range(-r..=r) as i8,
            );
            if !offsets.contains(&o) {
                offsets.push(o);
            }
        }
        let mut pairs = Vec::new();
        for i in 0..m as u8 {
            for j in 0..m as u8 {
                let (a, b) = (offsets[i as usize], offsets[j as usize]);
                let near =
                    (a.0 as i32 - b.0 as i32).abs() <= r && (a.1 as i32 - b.1 as i32).abs() <= r;
                if i != j && near && rng.random::<f32>() < 0.4 {
                    pairs.push((i, j));
                }
            }
        }
        TeamStep {
            observations: (0..m * fov.observation_len())
                .map(|_| rng.random::<bool>() as u8)
                .collect(),
            hidden: (0..m * HIDDEN)
                .map(|_| to_bf16(rng.random_range(-0.9f32..0.9)))
                .collect(),
            last_actions: (0..m).map(|_| rng.random_range(0..6u8)).collect(),
            offsets,
            pairs,
            action: 0,
            expert: 0,
            reward: 0.0,
        }
    }

    #[test]
    fn burn_forward_matches_the_runtime_on_the_same_weights() {
        for (l, members) in [(3, 3), (5, 4), (9, 5), (11, 2)] {
            let fov = Fov::new(l).unwrap();
            let weights = DccWeights::random(fov, 11);
            let device = Device::flex();
            let model = DccModel::from_weights(&weights, &device);
            let runtime = DccNetwork::new(&weights).unwrap();
            let steps: Vec<TeamStep> = (0..3).map(|s| random_step(fov, members, s)).collect();
            // A team of one beside bigger ones exercises the padding.
            let mut lone = random_step(fov, 1, 9);
            lone.pairs.clear();
            let all: Vec<&TeamStep> = steps.iter().chain([&lone]).collect();
            let batch = TeamBatch::new(&all, fov, &device);
            let q = model.forward_agent(&batch).into_data();
            let q = q.as_slice::<f32>().unwrap();
            let mut buffers = DccBuffers::default();
            for (i, s) in all.iter().enumerate() {
                let expected = runtime_q(&runtime, s, &mut buffers);
                for a in 0..ACTIONS {
                    let got = q[i * ACTIONS + a];
                    assert!(
                        (got - expected[a]).abs() < 1e-4 * (1.0 + expected[a].abs()),
                        "fov {fov} sample {i} action {a}: burn {got} runtime {}",
                        expected[a]
                    );
                }
            }
        }
    }

    #[test]
    fn weights_survive_the_round_trip_through_the_model() {
        let w = DccWeights::random(Fov::new(5).unwrap(), 2);
        let back = DccModel::from_weights(&w, &Device::flex()).to_weights();
        assert_eq!(w.tensors(), back.tensors());
    }
}
