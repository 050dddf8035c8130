//! The `Dcc(...)` scene policy: settings, the plugin, the agents' GRU hidden state component,
//! and the two systems — Talk runs the decision causal unit and the message rounds, Decide
//! takes the greedy (or ε-greedy, seeded) action from the Q-values, or with `shield: Pibt`
//! hands the Q-values to CS-PIBT (Veerapaneni et al., ICAPS 2024; `panofleet_pibt::shield`),
//! which turns them into one conflict-free joint action.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use bevy_ecs::prelude::*;
use panofleet_engine::prelude::*;
use panofleet_engine::rng::{StreamRng, agent_streams};
use panofleet_pibt::{ActionOrdering, CollisionShield, ShieldConfig};
use panofleet_systems::communication::{CommunicationLog, CommunicationScope};
use panofleet_systems::metrics::ShieldStats;
use panofleet_systems::observation::Observations;
use rand::RngExt;
use serde::Deserialize;

use crate::architecture::{ACTIONS, HIDDEN};
use crate::network::{Counterfactuals, DccBuffers, DccNetwork, StepInput};
use crate::weights::{DccWeights, WeightsError};

/// Settings as written in a scene: `Dcc()`, `Dcc(weights: "w.safetensors", fov: 9)`,
/// `Dcc(communication: Broadcast)`, `Dcc(epsilon: 0.1)`, `Dcc(shield: Pibt)`.
#[derive(Deserialize, Debug, Clone, PartialEq, Default)]
#[serde(rename = "Dcc", deny_unknown_fields)]
pub struct DccSettings {
    /// Safetensors file (relative to the scene file's folder); default: the shipped
    /// `plugins/dcc/weights/fov{l}.safetensors`.
    #[serde(default, deserialize_with = "present")]
    pub weights: Option<String>,
    /// Window side the weights are for; must equal the scene's `fov` (default: the scene's).
    #[serde(default, deserialize_with = "present")]
    pub fov: Option<Fov>,
    /// Whom agents request from: `Causal` (the decision causal unit, default) or `Broadcast`
    /// (DHC-style: the up-to-3 nearest agents in view).
    #[serde(default)]
    pub communication: CommunicationScope,
    /// Probability of a uniformly random action instead of the greedy one (exploration in
    /// training; default 0), drawn from the seeded stream `"dcc.explore"` of each agent.
    #[serde(default)]
    pub epsilon: f32,
    /// A collision shield between the network and the grid: `shield: Pibt` (CS-PIBT), or with
    /// options `shield: Pibt(swap: true, ordering: Sampled(temperature: 1.0))`. Default none:
    /// the network's actions go to the grid rules as they are.
    #[serde(default, deserialize_with = "present")]
    pub shield: Option<ShieldSettings>,
}

/// `shield: Pibt(...)` in `Dcc(...)`: CS-PIBT's options (read with
/// `PolicySpec::settings_with_bare`, so a bare `Pibt` is `Pibt()`).
#[derive(Deserialize, Debug, Clone, Copy, PartialEq, Default)]
#[serde(rename = "Pibt", deny_unknown_fields, default)]
pub struct ShieldSettings {
    /// LaCAM*'s corridor swap technique in the shield's PIBT (default false).
    pub swap: bool,
    /// How the Q-values become each agent's action order: `Sorted` (default) or
    /// `Sampled(temperature: t)` (softmax of Q / t, sampled without replacement).
    pub ordering: ActionOrdering,
    /// `patience: k`: an agent that has not come closer to its goal for k ticks ranks its
    /// cells by distance, as PIBT does, until it does (default none: CS-PIBT as published).
    #[serde(deserialize_with = "present")]
    pub patience: Option<u32>,
}

impl ShieldSettings {
    /// The example a refusal shows.
    pub const EXAMPLE: &'static str = "`shield: Pibt` or `shield: Pibt(swap: true, ordering: Sampled(temperature: 1.0), patience: 4)`";

    /// The shield's configuration.
    pub fn config(&self) -> ShieldConfig {
        ShieldConfig {
            swap: self.swap,
            ordering: self.ordering,
            patience: self.patience,
        }
    }
}

/// A field that is written is `Some` (scenes write `fov: 9`, not `fov: Some(9)`).
fn present<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// The folders searched for the shipped weights, in order: `$PANOFLEET_WEIGHTS` when set;
/// beside the installed program (`<bin>/weights/`, `<bin>/../share/panofleet/weights/`);
/// this crate's own `weights/` folder in the source tree the program was built from. The
/// working directory is never searched: a `plugins/dcc/weights/` planted there must not
/// shadow the weights that ship with the program.
pub fn weights_search_path() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(d) = std::env::var_os("PANOFLEET_WEIGHTS").filter(|d| !d.is_empty()) {
        dirs.push(PathBuf::from(d));
    }
    if let Some(bin) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        dirs.push(bin.join("weights"));
        dirs.push(bin.join("../share/panofleet/weights"));
    }
    dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("weights"));
    dirs
}

/// The shipped weights for window side `fov`: `fov{fov}.safetensors` in the first folder of
/// [`weights_search_path`] that has it (else the path it would have in the source tree).
pub fn default_weights_path(fov: Fov) -> PathBuf {
    let name = format!("fov{fov}.safetensors");
    let dirs = weights_search_path();
    dirs.iter()
        .map(|d| d.join(&name))
        .find(|p| p.is_file())
        .unwrap_or_else(|| dirs[dirs.len() - 1].join(&name))
}

/// The weights file the DCC policy of a world loaded (a resource, for summaries).
#[derive(Resource, Clone, Debug, PartialEq, Eq)]
pub struct DccWeightsFile(pub PathBuf);

/// [`DccPlugin`] built by the `Dcc(...)` factory: also records which file it loaded.
struct LoadedDcc {
    plugin: DccPlugin,
    file: PathBuf,
}

impl Plugin for LoadedDcc {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        self.plugin.build(sim)?;
        let file = std::fs::canonicalize(&self.file).unwrap_or_else(|_| self.file.clone());
        sim.insert_resource(DccWeightsFile(file));
        Ok(())
    }

    fn name(&self) -> &str {
        self.plugin.name()
    }
}

/// Networks already built, by file (path, length, modification time) and fov, so that many
/// episodes with the same weights load them once (also for other policies that run the
/// network, such as `Lacam(guide: Dcc)`).
pub fn load_network(path: &Path, fov: Fov) -> Result<Arc<DccNetwork>, WeightsError> {
    type Key = (PathBuf, u64, Option<std::time::SystemTime>, Fov);
    type Cache = Mutex<Vec<(Key, Arc<DccNetwork>)>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let meta = std::fs::metadata(path).ok();
    let key: Key = (
        path.to_path_buf(),
        meta.as_ref().map_or(0, |m| m.len()),
        meta.as_ref().and_then(|m| m.modified().ok()),
        fov,
    );
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    if let Some((_, net)) = cache.lock().unwrap().iter().find(|(k, _)| *k == key) {
        return Ok(net.clone());
    }
    let weights = DccWeights::load(path, fov)?;
    let net = Arc::new(DccNetwork::new(&weights).expect("checked weights build the network"));
    let mut c = cache.lock().unwrap();
    if c.len() >= 8 {
        c.remove(0);
    }
    c.push((key, net.clone()));
    Ok(net)
}

/// Registers `Dcc` for scene files.
pub struct DccPolicy;

impl PolicyFactory for DccPolicy {
    fn name(&self) -> &'static str {
        "Dcc"
    }

    fn summary(&self) -> &'static str {
        "learned Q-network with decision causal communication (DCC, thesis ch. 2)"
    }

    fn needs_observations(&self) -> bool {
        true
    }

    fn plugin(
        &self,
        spec: &PolicySpec,
        context: &PolicyContext,
    ) -> Result<Box<dyn Plugin>, PolicyRefusal> {
        let settings: DccSettings = spec.settings_with_bare(&["Pibt"]).map_err(|e| {
            PolicyRefusal::bad_settings(
                "Dcc",
                &e,
                "e.g. `Dcc()`, `Dcc(weights: \"fov9.safetensors\", fov: 9)`, `Dcc(communication: Broadcast)` or `Dcc(shield: Pibt)`",
            )
        })?;
        let fov = settings.fov.unwrap_or(context.fov);
        if fov != context.fov {
            return Err(PolicyRefusal::new(
                format!("Dcc(fov: {fov}) but the scene's fov is {}", context.fov),
                format!(
                    "set the scene's `fov: {fov}`, or drop `fov` from Dcc(...) to use the scene's"
                ),
            ));
        }
        if let Some(shield) = &settings.shield {
            shield.ordering.check().map_err(|(message, fix)| {
                PolicyRefusal::new(format!("Dcc(shield: Pibt(...)): {message}"), fix)
            })?;
            if shield.patience == Some(0) {
                return Err(PolicyRefusal::new(
                    "Dcc(shield: Pibt(patience: 0)) would never let the network choose",
                    "write a patience of at least 1 tick (e.g. `patience: 4`), or leave it out for CS-PIBT as published",
                ));
            }
        }
        if !(0.0..=1.0).contains(&settings.epsilon) {
            return Err(PolicyRefusal::new(
                format!("Dcc(epsilon: {}) is not a probability", settings.epsilon),
                "use a value between 0 and 1",
            ));
        }
        let path = match &settings.weights {
            Some(w) => context.resolve_path(w),
            None => default_weights_path(fov),
        };
        if settings.weights.is_none() && !path.exists() {
            return Err(PolicyRefusal::new(
                format!(
                    "no DCC weights are shipped for fov {fov} yet (looked for {})",
                    path.display()
                ),
                format!(
                    "train them (the training issue, docs/dcc.md), or write `Dcc(weights: \"path/to/fov{fov}.safetensors\")`; \
                     for a smoke test create random ones with \
                     `cargo run -p panofleet-dcc --example init_weights -- --fov {fov} --out {}`",
                    path.display()
                ),
            ));
        }
        let network = load_network(&path, fov).map_err(|e| {
            PolicyRefusal::new(e.to_string(), "see docs/dcc.md for the weight format")
        })?;
        Ok(Box::new(LoadedDcc {
            plugin: DccPlugin {
                network,
                scope: settings.communication,
                epsilon: settings.epsilon,
                role: DccRole::Acts,
                shield: settings.shield.map(|s| s.config()),
            },
            file: path,
        }))
    }
}

/// An agent's GRU hidden state (256 floats), carried from tick to tick; zero at episode start.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct HiddenState(pub Vec<f32>);

impl Default for HiddenState {
    fn default() -> Self {
        Self(vec![0.0; HIDDEN])
    }
}

/// Whether the network's choices become the agents' actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DccRole {
    /// The (ε-)greedy actions of the network are written to [`Actions`] (the `Dcc` policy).
    #[default]
    Acts,
    /// The network runs beside another policy that writes the actions (training on an
    /// expert's episodes): it still selects requests, communicates, computes Q-values and
    /// carries the GRU states from tick to tick, but never touches [`Actions`].
    Observes,
}

/// The DCC systems' sets, for plugins that order their own systems against them (a DAgger
/// trainer keeps the expert's actions before [`DccSystems::Act`] overwrites them).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DccSystems {
    /// `run_decision_causal_unit` (Talk).
    Communicate,
    /// `choose_dcc_actions` or `observe_dcc_step` (Decide).
    Act,
}

/// Adds the DCC systems.
///
/// | system | responsibility |
/// |---|---|
/// | `run_decision_causal_unit` | encoder + GRU over agents and counterfactual copies, request pairs, message rounds (Talk) |
/// | `choose_dcc_actions` | Q-values → greedy / ε-greedy action (through the CS-PIBT shield when one is set), hidden state back to the agents (Decide, role `Acts`) |
/// | `observe_dcc_step` | Q-values and hidden state back to the agents, actions left to another policy (Decide, role `Observes`) |
pub struct DccPlugin {
    /// The network.
    pub network: Arc<DccNetwork>,
    /// Whom agents request from.
    pub scope: CommunicationScope,
    /// Exploration probability.
    pub epsilon: f32,
    /// Whether the network's choices are the actions.
    pub role: DccRole,
    /// CS-PIBT between the network's choices and the grid (role `Acts` only).
    pub shield: Option<ShieldConfig>,
}

/// The policy's state between Talk and Decide, and its outputs of the last tick.
#[derive(Resource)]
pub struct DccRuntime {
    network: Arc<DccNetwork>,
    scope: CommunicationScope,
    epsilon: f32,
    explore: Vec<StreamRng>,
    hidden_in: Vec<f32>,
    last_actions: Vec<Option<Action>>,
    buffers: DccBuffers,
    shield: Option<CollisionShield>,
    first_choice: Vec<Action>,
}

impl DccRuntime {
    /// The network.
    pub fn network(&self) -> &DccNetwork {
        &self.network
    }

    /// `[agents × 5]` Q-values of the last tick (action order 0 up, 1 down, 2 left, 3 right, 4 stay).
    pub fn q_values(&self) -> &[f32] {
        &self.buffers.q
    }

    /// The greedy action index of every agent in the last tick (before exploration).
    pub fn greedy(&self) -> &[u8] {
        &self.buffers.greedy
    }

    /// The request pairs (i, j) of the last tick.
    pub fn pairs(&self) -> &[(u32, u32)] {
        &self.buffers.pairs
    }

    /// `[agents × 256]` GRU states that entered the last tick (zeros at episode start).
    pub fn hidden_in(&self) -> &[f32] {
        &self.hidden_in
    }

    /// `[agents × 256]` GRU states that left the last tick (after communication).
    pub fn hidden_out(&self) -> &[f32] {
        &self.buffers.hidden
    }

    /// Every agent's previous action as the last tick saw it (`None` at episode start).
    pub fn last_actions(&self) -> &[Option<Action>] {
        &self.last_actions
    }

    /// Observations encoded in the last tick (agents plus counterfactual copies).
    pub fn samples(&self) -> usize {
        self.buffers.samples()
    }

    /// The CS-PIBT shield, when the policy has one.
    pub fn shield(&self) -> Option<&CollisionShield> {
        self.shield.as_ref()
    }

    /// Every agent's action before the shield in the last tick (greedy or explored; empty
    /// without a shield).
    pub fn first_choice(&self) -> &[Action] {
        &self.first_choice
    }

    /// Switches how counterfactual copies are encoded (for side-by-side benchmarks; the
    /// results agree up to float rounding).
    pub fn set_counterfactuals(&mut self, mode: Counterfactuals) {
        Arc::make_mut(&mut self.network).set_counterfactuals(mode);
    }
}

impl Plugin for DccPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let seed = sim.scene().seed;
        let n = sim.instance().agents.starts.len();
        sim.enable_neighbour_lists();
        let world = sim.world_mut();
        if world.get_resource::<CommunicationLog>().is_none() {
            world.insert_resource(CommunicationLog::default());
        }
        let agents: Vec<Entity> = world
            .query_filtered::<Entity, With<AgentId>>()
            .iter(world)
            .collect();
        for e in agents {
            world.entity_mut(e).insert(HiddenState::default());
        }
        sim.insert_resource(DccRuntime {
            network: self.network.clone(),
            scope: self.scope,
            epsilon: match self.role {
                DccRole::Acts => self.epsilon,
                DccRole::Observes => 0.0,
            },
            explore: agent_streams(seed, "dcc.explore", n),
            hidden_in: Vec::new(),
            last_actions: Vec::new(),
            buffers: DccBuffers::default(),
            shield: match self.role {
                DccRole::Acts => self.shield.map(|c| CollisionShield::new(n, seed, c)),
                DccRole::Observes => None,
            },
            first_choice: Vec::new(),
        });
        if self.shield.is_some() && self.role == DccRole::Acts {
            sim.insert_resource(ShieldStats::default());
        }
        sim.add_systems(
            SimSystems::Talk,
            run_decision_causal_unit.in_set(DccSystems::Communicate),
        );
        match self.role {
            DccRole::Acts => sim.add_systems(
                SimSystems::Decide,
                choose_dcc_actions.in_set(DccSystems::Act),
            ),
            DccRole::Observes => {
                sim.add_systems(SimSystems::Decide, observe_dcc_step.in_set(DccSystems::Act))
            }
        };
        Ok(())
    }

    fn name(&self) -> &str {
        "DccPlugin"
    }
}

/// Talk: gathers hidden states and last actions by id (zero at episode start), runs encoder +
/// GRU for every agent and counterfactual copy, picks the request pairs, records them in
/// [`CommunicationLog`] and runs the request and reply rounds.
pub fn run_decision_causal_unit(
    obs: Res<Observations>,
    index: Res<AgentIndex>,
    episode: Res<EpisodeState>,
    parallelism: Res<Parallelism>,
    agents: Query<(&AgentId, &HiddenState, &LastAction)>,
    mut runtime: ResMut<DccRuntime>,
    mut log: ResMut<CommunicationLog>,
) {
    let rt = &mut *runtime;
    let n = index.len();
    rt.hidden_in.resize(n * HIDDEN, 0.0);
    rt.last_actions.resize(n, None);
    if episode.tick == 0 {
        rt.hidden_in.fill(0.0);
        rt.last_actions.fill(None);
    } else {
        for (id, hidden, last) in &agents {
            let i = id.0 as usize;
            rt.hidden_in[i * HIDDEN..(i + 1) * HIDDEN].copy_from_slice(&hidden.0);
            rt.last_actions[i] = last.0;
        }
    }
    let input = StepInput {
        observations: &obs.data,
        positions: &index.positions,
        neighbour_offsets: &obs.offsets,
        neighbours: &obs.neighbours,
        last_actions: &rt.last_actions,
        hidden: &rt.hidden_in,
    };
    rt.network
        .select_requests(&input, rt.scope, &parallelism, &mut rt.buffers);
    log.record(rt.buffers.pairs.iter().copied());
    rt.network.communicate(&index.positions, &mut rt.buffers);
}

/// Q-values of the communicated hidden states, and the hidden states back onto the agents.
fn finish_step(rt: &mut DccRuntime, agents: &mut Query<(&AgentId, &mut HiddenState)>) {
    rt.network.q_values(&mut rt.buffers);
    for (id, mut hidden) in agents.iter_mut() {
        let i = id.0 as usize;
        hidden
            .0
            .copy_from_slice(&rt.buffers.hidden[i * HIDDEN..(i + 1) * HIDDEN]);
    }
}

/// What the shielded Decide system reads besides the network's outputs.
#[derive(bevy_ecs::system::SystemParam)]
pub struct ShieldInputs<'w> {
    index: Res<'w, AgentIndex>,
    grid: Res<'w, OccupancyGrid>,
    distances: Res<'w, GoalDistances>,
    episode: Res<'w, EpisodeState>,
    stats: Option<ResMut<'w, ShieldStats>>,
}

/// Decide (role `Acts`): Q-values of the communicated hidden states, the greedy action (or
/// with probability ε a uniformly random one), and the hidden states back onto the agents.
/// With a shield, CS-PIBT turns the Q-values into the joint action instead (the greedy or
/// explored action is the first choice it is compared with), timed into [`ShieldStats`].
pub fn choose_dcc_actions(
    mut runtime: ResMut<DccRuntime>,
    mut actions: ResMut<Actions>,
    mut agents: Query<(&AgentId, &mut HiddenState)>,
    inputs: ShieldInputs,
) {
    let rt = &mut *runtime;
    finish_step(rt, &mut agents);
    for (i, &g) in rt.buffers.greedy.iter().enumerate() {
        let mut a = g as usize;
        if rt.epsilon > 0.0 {
            let rng = &mut rt.explore[i];
            if rng.random::<f32>() < rt.epsilon {
                a = rng.random_range(0..ACTIONS as u32) as usize;
            }
        }
        actions.0[i] = Action::from_index(a).expect("five actions");
    }
    let Some(shield) = &mut rt.shield else {
        return;
    };
    let started = Instant::now();
    if inputs.episode.tick == 0 {
        shield.reset();
    }
    rt.first_choice.clear();
    rt.first_choice.extend_from_slice(&actions.0);
    shield.step(
        &inputs.grid.map,
        inputs.grid.version,
        &inputs.index.positions,
        &inputs.index.goals,
        &inputs.distances.tables,
        &rt.buffers.q,
        &rt.first_choice,
        &mut actions.0,
    );
    if let Some(mut stats) = inputs.stats {
        let counts = shield.counts();
        stats.decisions = counts.decisions;
        stats.overrides = counts.overrides;
        stats.impatient = counts.impatient;
        stats.time += started.elapsed();
        stats.ticks += 1;
    }
}

/// Decide (role `Observes`): Q-values and the hidden states back onto the agents; another
/// policy writes the actions.
pub fn observe_dcc_step(
    mut runtime: ResMut<DccRuntime>,
    mut agents: Query<(&AgentId, &mut HiddenState)>,
) {
    finish_step(&mut runtime, &mut agents);
}
