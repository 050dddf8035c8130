//! The DCC Q-network at run time (thesis §2.4): observation encoder → GRU, the decision
//! causal unit over counterfactual copies (eq. 2.1), request and reply attention rounds with
//! GRU updates (eqs. 2.2–2.3) and the dueling head Q = V + A − mean(A) (eq. 2.4), batched over
//! all agents and all copies in contiguous buffers that are reused from tick to tick.

use panofleet_engine::grid::{Action, Cell};
use panofleet_engine::resources::Parallelism;
use panofleet_systems::communication::{
    BROADCAST_LIMIT, CommunicationScope, Round, causal_requests, nearest_requests,
};
use panofleet_systems::inference::{
    Activation, Conv2d, ConvStack, EditCache, GruCell, InferenceError, InputEdit, LayerNorm,
    Linear, argmax, attend_senders, with_scratch,
};

use crate::architecture::*;
use crate::weights::DccWeights;

/// Rows of the per-sample GRU handled by one parallel chunk, by batch size only (never by
/// thread count): larger chunks amortise `gemm`'s packing of the 768 × 256 weight.
fn gru_chunk_rows(samples: usize) -> usize {
    if samples < 128 { 16 } else { 64 }
}

/// One tick's inputs, by agent id.
#[derive(Clone, Copy, Debug)]
pub struct StepInput<'a> {
    /// `[agents × 6 × l × l]` observations (the Sense stage's buffer).
    pub observations: &'a [f32],
    /// Each agent's cell.
    pub positions: &'a [Cell],
    /// CSR offsets of the neighbour lists (agents + 1 entries).
    pub neighbour_offsets: &'a [u32],
    /// Neighbours (agents in the window, ascending ids) of every agent, concatenated.
    pub neighbours: &'a [u32],
    /// Each agent's previous action (`None` at episode start: a zero one-hot).
    pub last_actions: &'a [Option<Action>],
    /// `[agents × 256]` GRU hidden state from the previous tick (zeros at episode start).
    pub hidden: &'a [f32],
}

/// A communication layer: LayerNorm, query from the receiver, keys and values from the
/// sender's hidden state and the relative-position embedding, attention, head aggregation,
/// GRU update of the receivers.
#[derive(Clone, Debug)]
struct CommLayer {
    norm: LayerNorm,
    query: Linear,
    key_hidden: Linear,
    value_hidden: Linear,
    /// `[l² × 128]`: the position part of the keys (with the key bias), by one-hot index.
    key_position: Vec<f32>,
    /// `[l² × 128]`: the same for the values.
    value_position: Vec<f32>,
    head_agg: Linear,
    update: GruCell,
}

/// How the counterfactual copies of the decision causal unit are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Counterfactuals {
    /// As deltas from the agent's own encoding, confined to the pixels the removed neighbour
    /// can reach ([`ConvStack::forward_with_edits`]); equal to `Full` up to float rounding.
    #[default]
    Delta,
    /// Each copy materialised and run through the whole encoder (the reference's way).
    Full,
}

/// The network, ready to run.
#[derive(Clone, Debug)]
pub struct DccNetwork {
    architecture: DccArchitecture,
    counterfactuals: Counterfactuals,
    encoder: ConvStack,
    /// W_ih on the encoder output, with b_ih.
    recurrent_latent: Linear,
    /// `[5 × 768]`: W_ih's columns of the last-action one-hot.
    recurrent_action: Vec<f32>,
    /// W_hh with b_hh.
    recurrent_hidden: Linear,
    comm: [CommLayer; 2],
    adv: Linear,
    state: Linear,
}

/// Reusable buffers of one network step; the outputs are public.
#[derive(Clone, Debug, Default)]
pub struct DccBuffers {
    /// Request pairs (i, j) of this tick: i requests from j.
    pub pairs: Vec<(u32, u32)>,
    /// `[agents × 256]`: hidden state after the GRU and (once [`DccNetwork::communicate`] ran)
    /// after the communication rounds.
    pub hidden: Vec<f32>,
    /// `[agents × 5]`: Q-values (after [`DccNetwork::q_values`]).
    pub q: Vec<f32>,
    /// Greedy action index of each agent (after [`DccNetwork::q_values`]).
    pub greedy: Vec<u8>,
    sample_agent: Vec<u32>,
    own_sample: Vec<usize>,
    observations: Vec<f32>,
    latent: Vec<f32>,
    hidden_gates: Vec<f32>,
    sample_hidden: Vec<f32>,
    sample_adv: Vec<f32>,
    sample_state: Vec<f32>,
    sample_greedy: Vec<u8>,
    own_greedy: Vec<u8>,
    without_greedy: Vec<u8>,
    round: Round,
    receivers: Vec<u32>,
    receiver_offsets: Vec<usize>,
    normed: Vec<f32>,
    gathered: Vec<f32>,
    query: Vec<f32>,
    key_h: Vec<f32>,
    value_h: Vec<f32>,
    keys: Vec<f32>,
    values: Vec<f32>,
    attended: Vec<f32>,
    aggregated: Vec<f32>,
    receiver_hidden: Vec<f32>,
    updated: Vec<f32>,
    gates: Vec<f32>,
    scores: Vec<f32>,
    edits: Vec<InputEdit>,
    own_latent: Vec<f32>,
    edit_latent: Vec<f32>,
    edit_cache: EditCache,
}

impl DccBuffers {
    /// Observations encoded in the last step (agents plus counterfactual copies).
    pub fn samples(&self) -> usize {
        self.sample_agent.len()
    }
}

fn tensor<'a>(w: &'a DccWeights, name: &str) -> &'a [f32] {
    w.get(name)
        .unwrap_or_else(|| panic!("checked weights lack `{name}`"))
}

/// The one-hot index of a relative offset (dr, dc) in a window of radius r: (dr + r) +
/// (dc + r)·(2r + 1), the reference's column-major convention.
pub fn position_index(dr: i32, dc: i32, radius: i32) -> usize {
    ((dr + radius) + (dc + radius) * (2 * radius + 1)) as usize
}

impl CommLayer {
    fn new(w: &DccWeights, prefix: &str, cells: usize) -> Result<Self, InferenceError> {
        let t = |n: &str| tensor(w, &format!("{prefix}.{n}"));
        let m = HEADS * HEAD_DIM;
        let inputs = HIDDEN + POSITION_EMBEDDING;
        let embed = Linear::from_torch(
            t("position_embeddings.weight"),
            Some(t("position_embeddings.bias")),
            POSITION_EMBEDDING,
            cells,
        )?;
        // The embedding of every one-hot: the identity matrix through the layer.
        let mut identity = vec![0.0; cells * cells];
        for c in 0..cells {
            identity[c * cells + c] = 1.0;
        }
        let mut embeddings = vec![0.0; cells * POSITION_EMBEDDING];
        embed.forward(&identity, cells, &mut embeddings);
        let key = Linear::from_torch(
            t("message_key.weight"),
            Some(t("message_key.bias")),
            m,
            inputs,
        )?;
        let value = Linear::from_torch(
            t("message_value.weight"),
            Some(t("message_value.bias")),
            m,
            inputs,
        )?;
        let mut key_position = vec![0.0; cells * m];
        key.input_slice(HIDDEN..inputs, true)
            .forward(&embeddings, cells, &mut key_position);
        let mut value_position = vec![0.0; cells * m];
        value
            .input_slice(HIDDEN..inputs, true)
            .forward(&embeddings, cells, &mut value_position);
        Ok(Self {
            norm: LayerNorm::new(t("norm.weight"), t("norm.bias"), LayerNorm::DEFAULT_EPS)?,
            query: Linear::from_torch(
                t("hidden_query.weight"),
                Some(t("hidden_query.bias")),
                m,
                HIDDEN,
            )?,
            key_hidden: key.input_slice(0..HIDDEN, false),
            value_hidden: value.input_slice(0..HIDDEN, false),
            key_position,
            value_position,
            head_agg: Linear::from_torch(t("head_agg.weight"), Some(t("head_agg.bias")), m, m)?,
            update: GruCell::from_torch(
                t("update.weight_ih"),
                t("update.weight_hh"),
                t("update.bias_ih"),
                t("update.bias_hh"),
                m,
                HIDDEN,
            )?,
        })
    }

    /// One round: every receiver attends over its senders and updates its hidden state;
    /// agents that hear nobody keep theirs.
    fn run(
        &self,
        round: &Round,
        positions: &[Cell],
        radius: i32,
        hidden: &mut [f32],
        b: &mut DccBuffers,
    ) {
        let n = positions.len();
        let m = HEADS * HEAD_DIM;
        b.receivers.clear();
        b.receiver_offsets.clear();
        b.receiver_offsets.push(0);
        for r in 0..n {
            let count = round.senders_of(r).len();
            if count > 0 {
                b.receivers.push(r as u32);
                b.receiver_offsets
                    .push(b.receiver_offsets.last().unwrap() + count);
            }
        }
        let rc = b.receivers.len();
        if rc == 0 {
            return;
        }
        b.normed.resize(n * HIDDEN, 0.0);
        self.norm.forward(hidden, &mut b.normed);
        b.key_h.resize(n * m, 0.0);
        b.value_h.resize(n * m, 0.0);
        self.key_hidden.forward(&b.normed, n, &mut b.key_h);
        self.value_hidden.forward(&b.normed, n, &mut b.value_h);
        b.gathered.resize(rc * HIDDEN, 0.0);
        b.receiver_hidden.resize(rc * HIDDEN, 0.0);
        for (k, &r) in b.receivers.iter().enumerate() {
            let r = r as usize;
            b.gathered[k * HIDDEN..(k + 1) * HIDDEN]
                .copy_from_slice(&b.normed[r * HIDDEN..(r + 1) * HIDDEN]);
            b.receiver_hidden[k * HIDDEN..(k + 1) * HIDDEN]
                .copy_from_slice(&hidden[r * HIDDEN..(r + 1) * HIDDEN]);
        }
        b.query.resize(rc * m, 0.0);
        self.query.forward(&b.gathered, rc, &mut b.query);
        let pairs = round.len();
        b.keys.resize(pairs * m, 0.0);
        b.values.resize(pairs * m, 0.0);
        let mut p = 0;
        for &r in &b.receivers {
            let to = positions[r as usize];
            for &s in round.senders_of(r as usize) {
                let from = positions[s as usize];
                let idx = position_index(to.row - from.row, to.col - from.col, radius);
                let s = s as usize;
                let (kd, vd) = (
                    &mut b.keys[p * m..(p + 1) * m],
                    &mut b.values[p * m..(p + 1) * m],
                );
                let (kh, vh) = (&b.key_h[s * m..(s + 1) * m], &b.value_h[s * m..(s + 1) * m]);
                let (kp, vp) = (
                    &self.key_position[idx * m..(idx + 1) * m],
                    &self.value_position[idx * m..(idx + 1) * m],
                );
                for c in 0..m {
                    kd[c] = kh[c] + kp[c];
                    vd[c] = vh[c] + vp[c];
                }
                p += 1;
            }
        }
        b.attended.resize(rc * m, 0.0);
        attend_senders(
            &b.query,
            &b.keys,
            &b.values,
            &b.receiver_offsets,
            HEADS,
            HEAD_DIM,
            &mut b.scores,
            &mut b.attended,
        );
        b.aggregated.resize(rc * m, 0.0);
        self.head_agg.forward(&b.attended, rc, &mut b.aggregated);
        b.updated.resize(rc * HIDDEN, 0.0);
        self.update.forward(
            &b.aggregated,
            &b.receiver_hidden,
            rc,
            &mut b.gates,
            &mut b.updated,
        );
        for (k, &r) in b.receivers.iter().enumerate() {
            let r = r as usize;
            hidden[r * HIDDEN..(r + 1) * HIDDEN]
                .copy_from_slice(&b.updated[k * HIDDEN..(k + 1) * HIDDEN]);
        }
    }
}

impl DccNetwork {
    /// Builds the run-time network from checked weights.
    pub fn new(weights: &DccWeights) -> Result<Self, InferenceError> {
        let arch = weights.architecture().clone();
        let mut layers = Vec::new();
        let mut cin = OBSERVATION_CHANNELS;
        for (k, &cout) in arch.conv_channels.iter().enumerate() {
            layers.push(Conv2d::from_torch(
                tensor(weights, &format!("obs_encoder.{}.weight", 2 * k)),
                tensor(weights, &format!("obs_encoder.{}.bias", 2 * k)),
                cout,
                cin,
                3,
                Activation::LeakyRelu(LEAKY_SLOPE),
            )?);
            cin = cout;
        }
        let encoder = ConvStack::new(layers, OBSERVATION_CHANNELS, arch.fov.side() as usize)?;
        let gates = 3 * HIDDEN;
        let recurrent = Linear::from_torch(
            tensor(weights, "recurrent.weight_ih"),
            Some(tensor(weights, "recurrent.bias_ih")),
            gates,
            HIDDEN + ACTIONS,
        )?;
        let w_ih = tensor(weights, "recurrent.weight_ih");
        let mut recurrent_action = vec![0.0; ACTIONS * gates];
        for a in 0..ACTIONS {
            for g in 0..gates {
                recurrent_action[a * gates + g] = w_ih[g * (HIDDEN + ACTIONS) + HIDDEN + a];
            }
        }
        let cells = arch.window_cells();
        Ok(Self {
            encoder,
            recurrent_latent: recurrent.input_slice(0..HIDDEN, true),
            recurrent_action,
            recurrent_hidden: Linear::from_torch(
                tensor(weights, "recurrent.weight_hh"),
                Some(tensor(weights, "recurrent.bias_hh")),
                gates,
                HIDDEN,
            )?,
            comm: [
                CommLayer::new(weights, "comm.request_comm", cells)?,
                CommLayer::new(weights, "comm.reply_comm", cells)?,
            ],
            adv: Linear::from_torch(
                tensor(weights, "adv.weight"),
                Some(tensor(weights, "adv.bias")),
                ACTIONS,
                HIDDEN,
            )?,
            state: Linear::from_torch(
                tensor(weights, "state.weight"),
                Some(tensor(weights, "state.bias")),
                1,
                HIDDEN,
            )?,
            architecture: arch,
            counterfactuals: Counterfactuals::default(),
        })
    }

    /// Chooses how counterfactual copies are encoded (default [`Counterfactuals::Delta`]).
    pub fn set_counterfactuals(&mut self, mode: Counterfactuals) {
        self.counterfactuals = mode;
    }

    /// The architecture.
    pub fn architecture(&self) -> &DccArchitecture {
        &self.architecture
    }

    /// Multiply-adds of the encoder for one observation.
    pub fn encoder_macs(&self) -> usize {
        self.encoder.macs_per_sample()
    }

    /// Runs the encoder alone on `samples` observations into `out` (`[samples × 256]`), for
    /// throughput measurements.
    pub fn encode(
        &self,
        observations: &[f32],
        samples: usize,
        out: &mut [f32],
        parallelism: &Parallelism,
    ) {
        self.encoder
            .forward(observations, samples, out, parallelism);
    }

    /// All three phases of one tick: [`select_requests`](Self::select_requests),
    /// [`communicate`](Self::communicate), [`q_values`](Self::q_values).
    pub fn step(
        &self,
        input: &StepInput<'_>,
        scope: CommunicationScope,
        parallelism: &Parallelism,
        b: &mut DccBuffers,
    ) {
        self.select_requests(input, scope, parallelism, b);
        self.communicate(input.positions, b);
        self.q_values(b);
    }

    /// Encoder → GRU for every agent and (under [`CommunicationScope::Causal`]) for every
    /// counterfactual copy — agent i's observation with neighbour j's cell cleared in the
    /// agents channel — in one batch; then the request pairs: eq. 2.1 (the copies' greedy
    /// actions against the agent's own) or the nearest agents in view. Leaves the agents'
    /// pre-communication hidden states in `b.hidden` and the pairs in `b.pairs`.
    pub fn select_requests(
        &self,
        input: &StepInput<'_>,
        scope: CommunicationScope,
        parallelism: &Parallelism,
        b: &mut DccBuffers,
    ) {
        let n = input.positions.len();
        let obs_len = self.architecture.observation_len();
        let l = self.architecture.fov.side() as usize;
        let radius = self.architecture.radius();
        assert_eq!(
            input.observations.len(),
            n * obs_len,
            "observation buffer does not fit {n} agents at fov {l}"
        );
        assert_eq!(
            input.hidden.len(),
            n * HIDDEN,
            "hidden state does not fit {n} agents"
        );
        let causal = scope == CommunicationScope::Causal;
        // Samples: each agent's own observation, followed by its counterfactual copies.
        b.sample_agent.clear();
        b.own_sample.clear();
        for i in 0..n {
            b.own_sample.push(b.sample_agent.len());
            b.sample_agent.push(i as u32);
            if causal {
                let count = (input.neighbour_offsets[i + 1] - input.neighbour_offsets[i]) as usize;
                b.sample_agent.extend(std::iter::repeat_n(i as u32, count));
            }
        }
        let samples = b.sample_agent.len();
        b.latent.resize(samples * HIDDEN, 0.0);
        if causal && self.counterfactuals == Counterfactuals::Delta {
            b.edits.clear();
            for i in 0..n {
                let p = input.positions[i];
                let (first, last) = (
                    input.neighbour_offsets[i] as usize,
                    input.neighbour_offsets[i + 1] as usize,
                );
                for &j in &input.neighbours[first..last] {
                    let q = input.positions[j as usize];
                    let (wr, wc) = (q.row - p.row + radius, q.col - p.col + radius);
                    debug_assert!(wr >= 0 && wc >= 0 && (wr as usize) < l && (wc as usize) < l);
                    b.edits.push(InputEdit {
                        sample: i as u32,
                        channel: 0,
                        row: wr as u16,
                        col: wc as u16,
                        value: 0.0,
                    });
                }
            }
            b.own_latent.resize(n * HIDDEN, 0.0);
            b.edit_latent.resize(b.edits.len() * HIDDEN, 0.0);
            self.encoder.forward_with_edits(
                input.observations,
                n,
                &b.edits,
                &mut b.own_latent,
                &mut b.edit_latent,
                &mut b.edit_cache,
                parallelism,
            );
            // Sample order: each agent's own encoding, then its copies (edits are in the same order).
            let mut e = 0;
            for i in 0..n {
                let s0 = b.own_sample[i];
                b.latent[s0 * HIDDEN..(s0 + 1) * HIDDEN]
                    .copy_from_slice(&b.own_latent[i * HIDDEN..(i + 1) * HIDDEN]);
                let count = (input.neighbour_offsets[i + 1] - input.neighbour_offsets[i]) as usize;
                b.latent[(s0 + 1) * HIDDEN..(s0 + 1 + count) * HIDDEN]
                    .copy_from_slice(&b.edit_latent[e * HIDDEN..(e + count) * HIDDEN]);
                e += count;
            }
        } else {
            b.observations.resize(samples * obs_len, 0.0);
            for i in 0..n {
                let own = &input.observations[i * obs_len..(i + 1) * obs_len];
                let s0 = b.own_sample[i];
                b.observations[s0 * obs_len..(s0 + 1) * obs_len].copy_from_slice(own);
                if !causal {
                    continue;
                }
                let p = input.positions[i];
                let first = input.neighbour_offsets[i] as usize;
                let last = input.neighbour_offsets[i + 1] as usize;
                for (k, &j) in input.neighbours[first..last].iter().enumerate() {
                    let s = s0 + 1 + k;
                    let dst = &mut b.observations[s * obs_len..(s + 1) * obs_len];
                    dst.copy_from_slice(own);
                    let q = input.positions[j as usize];
                    let (wr, wc) = (q.row - p.row + radius, q.col - p.col + radius);
                    debug_assert!(wr >= 0 && wc >= 0 && (wr as usize) < l && (wc as usize) < l);
                    dst[wr as usize * l + wc as usize] = 0.0;
                }
            }
            self.encoder
                .forward(&b.observations, samples, &mut b.latent, parallelism);
        }
        // W_hh h + b_hh is shared by an agent's copies: once per agent.
        let gates = 3 * HIDDEN;
        b.hidden_gates.resize(n * gates, 0.0);
        self.recurrent_hidden
            .forward(input.hidden, n, &mut b.hidden_gates);
        b.sample_hidden.resize(samples * HIDDEN, 0.0);
        {
            let (latent, agents, hg) = (&b.latent, &b.sample_agent, &b.hidden_gates);
            let chunk_rows = gru_chunk_rows(samples);
            parallelism.for_each_chunk_mut(&mut b.sample_hidden, chunk_rows * HIDDEN, |c, out| {
                let first = c * chunk_rows;
                let rows = out.len() / HIDDEN;
                with_scratch(|gi| {
                    gi.resize(rows * gates, 0.0);
                    self.recurrent_latent.forward(
                        &latent[first * HIDDEN..(first + rows) * HIDDEN],
                        rows,
                        gi,
                    );
                    for r in 0..rows {
                        let i = agents[first + r] as usize;
                        let g = &mut gi[r * gates..(r + 1) * gates];
                        if let Some(a) = input.last_actions[i] {
                            let col =
                                &self.recurrent_action[a.index() * gates..(a.index() + 1) * gates];
                            for (x, w) in g.iter_mut().zip(col) {
                                *x += w;
                            }
                        }
                        GruCell::combine(
                            g,
                            &hg[i * gates..(i + 1) * gates],
                            &input.hidden[i * HIDDEN..(i + 1) * HIDDEN],
                            &mut out[r * HIDDEN..(r + 1) * HIDDEN],
                        );
                    }
                });
            });
        }
        b.hidden.resize(n * HIDDEN, 0.0);
        for i in 0..n {
            let s = b.own_sample[i];
            b.hidden[i * HIDDEN..(i + 1) * HIDDEN]
                .copy_from_slice(&b.sample_hidden[s * HIDDEN..(s + 1) * HIDDEN]);
        }
        b.pairs.clear();
        match scope {
            CommunicationScope::Causal => {
                dueling(
                    &self.adv,
                    &self.state,
                    &b.sample_hidden,
                    samples,
                    &mut b.sample_adv,
                    &mut b.sample_state,
                    &mut b.sample_greedy,
                    None,
                );
                b.own_greedy.clear();
                b.own_greedy
                    .extend(b.own_sample.iter().map(|&s| b.sample_greedy[s]));
                b.without_greedy.clear();
                for i in 0..n {
                    let count =
                        (input.neighbour_offsets[i + 1] - input.neighbour_offsets[i]) as usize;
                    let s0 = b.own_sample[i];
                    b.without_greedy
                        .extend_from_slice(&b.sample_greedy[s0 + 1..s0 + 1 + count]);
                }
                causal_requests(
                    input.neighbour_offsets,
                    input.neighbours,
                    &b.own_greedy,
                    &b.without_greedy,
                    &mut b.pairs,
                );
            }
            CommunicationScope::Broadcast => {
                nearest_requests(
                    input.neighbour_offsets,
                    input.neighbours,
                    input.positions,
                    BROADCAST_LIMIT,
                    &mut b.pairs,
                );
            }
        }
    }

    /// The request round (i → j for each pair) and the reply round (j → i), each updating
    /// the hidden state of the agents that received a message (`b.hidden`, in place).
    pub fn communicate(&self, positions: &[Cell], b: &mut DccBuffers) {
        if b.pairs.is_empty() {
            return;
        }
        let n = positions.len();
        let radius = self.architecture.radius();
        let mut hidden = std::mem::take(&mut b.hidden);
        let mut round = std::mem::take(&mut b.round);
        for (layer, reply) in self.comm.iter().zip([false, true]) {
            round.fill(&b.pairs, n, reply);
            layer.run(&round, positions, radius, &mut hidden, b);
        }
        b.round = round;
        b.hidden = hidden;
    }

    /// Q-values of the agents' hidden states (`b.q`) and the greedy actions (`b.greedy`).
    pub fn q_values(&self, b: &mut DccBuffers) {
        let n = b.hidden.len() / HIDDEN;
        let mut q = std::mem::take(&mut b.q);
        dueling(
            &self.adv,
            &self.state,
            &b.hidden,
            n,
            &mut b.sample_adv,
            &mut b.sample_state,
            &mut b.greedy,
            Some(&mut q),
        );
        b.q = q;
    }
}

/// Q = (V + A) − mean(A) (the reference's order of operations) and the greedy action of each row.
#[allow(clippy::too_many_arguments)]
fn dueling(
    adv: &Linear,
    state: &Linear,
    hidden: &[f32],
    rows: usize,
    adv_out: &mut Vec<f32>,
    state_out: &mut Vec<f32>,
    greedy: &mut Vec<u8>,
    q_out: Option<&mut Vec<f32>>,
) {
    adv_out.resize(rows * ACTIONS, 0.0);
    state_out.resize(rows, 0.0);
    adv.forward(hidden, rows, adv_out);
    state.forward(hidden, rows, state_out);
    greedy.clear();
    for r in 0..rows {
        let a = &mut adv_out[r * ACTIONS..(r + 1) * ACTIONS];
        let mean = a.iter().sum::<f32>() / ACTIONS as f32;
        let v = state_out[r];
        for x in a.iter_mut() {
            *x = (v + *x) - mean;
        }
        greedy.push(argmax(a) as u8);
    }
    if let Some(q) = q_out {
        q.clear();
        q.extend_from_slice(&adv_out[..rows * ACTIONS]);
    }
}
