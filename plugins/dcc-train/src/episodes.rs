//! Training episodes through the engine: a curriculum instance in its own ECS world, the DCC
//! runtime (plugins/dcc) running the decision causal unit and the message rounds every tick,
//! and either the network's ε-greedy actions (DQN actors) or LaCAM's plan (imitation data,
//! the network then only supplies the hidden states and communication masks); every tick is
//! recorded as [`TeamStep`]s of the chosen agents.

use std::sync::Arc;

use bevy_ecs::prelude::*;
use panofleet_dcc::architecture::{ACTIONS, HIDDEN};
use panofleet_dcc::network::{DccBuffers, DccNetwork, StepInput};
use panofleet_engine::map::generate_instance;
use panofleet_engine::prelude::*;
use panofleet_engine::rng::{StreamRng, stream};
use panofleet_systems::communication::{CommunicationLog, CommunicationScope};
use panofleet_systems::observation::Observations;
use rand::RngExt;

use crate::curriculum::Curriculum;
use crate::team::{TeamStep, TickView};

/// An episode that could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    /// The instance generator could not place the agents.
    #[error("cannot generate a training instance: {0}")]
    Instance(String),
    /// The world could not be built.
    #[error("cannot build the training world: {0}")]
    Build(String),
}

/// Who chooses the actions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Driver {
    /// The network, ε-greedy (ε per agent per tick, seeded).
    Network {
        /// Exploration probability.
        epsilon: f32,
    },
    /// LaCAM plans the instance; the network runs alongside for hidden states and masks.
    Expert {
        /// LaCAM's search iterations.
        iterations: u64,
    },
    /// DAgger (Ross et al. 2011): the greedy network plays, and every tick LaCAM plans again
    /// from where the agents stand; its next step is each agent's expert label.
    Dagger {
        /// LaCAM's search iterations per plan.
        iterations: u64,
    },
}

/// LaCAM for expert plans and labels: first solutions, no refinement.
fn lacam(iterations: u64) -> panofleet_lacam::LacamPlugin {
    panofleet_lacam::LacamPlugin {
        settings: panofleet_lacam::LacamSettings {
            refine: false,
            iterations,
            lns_iterations: 0,
            ..Default::default()
        },
    }
}

/// Which agents' views are recorded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recorded {
    /// Agent 0 only (DQN actors, as DCC does).
    AgentZero,
    /// Every agent (imitation data).
    All,
}

/// One instance to play.
#[derive(Clone, Debug)]
pub struct EpisodeSpec {
    /// Map and agents.
    pub instance: Instance,
    /// The scene seed (tie-breaks, exploration draws).
    pub seed: u64,
    /// Window side.
    pub fov: u32,
    /// Episode length limit, ticks.
    pub max_steps: u32,
    /// The curriculum setting it was drawn from (agents, side).
    pub setting: (usize, u32),
}

/// A played episode.
#[derive(Clone, Debug)]
pub struct Episode {
    /// The curriculum setting.
    pub setting: (usize, u32),
    /// For each recorded agent, one [`TeamStep`] per tick.
    pub steps: Vec<Vec<TeamStep>>,
    /// All agents stood on their goals at once.
    pub solved: bool,
    /// Ticks run.
    pub ticks: u32,
    /// Request-reply pairs over the episode.
    pub pairs: u64,
}

/// Draws a curriculum instance: a setting, a density, a map and agents, all from the stream
/// (`seed`, `"train.instance"`, `id`).
pub fn draw_episode(
    curriculum: &Curriculum,
    seed: u64,
    id: u64,
    fov: u32,
    max_steps: u32,
) -> Result<EpisodeSpec, EpisodeError> {
    let mut rng = stream(seed, "train.instance", id);
    let setting = curriculum.draw(&mut rng);
    let density = curriculum.draw_density(&mut rng);
    let (map, agents) = generate_instance(setting.1, setting.1, density, setting.0, &mut rng)
        .or_else(|_| generate_instance(setting.1, setting.1, 0.1, setting.0, &mut rng))
        .map_err(|e| EpisodeError::Instance(e.to_string()))?;
    Ok(EpisodeSpec {
        instance: Instance { map, agents },
        seed: rng.random::<u64>(),
        fov,
        max_steps,
        setting,
    })
}

/// The network's per-tick state in a training world.
#[derive(Resource)]
pub struct Recorder {
    network: Arc<DccNetwork>,
    epsilon: f32,
    explore: Vec<StreamRng>,
    /// GRU states entering the current tick, `[agents × 256]`.
    pub hidden_in: Vec<f32>,
    /// GRU states leaving the tick (after communication).
    pub hidden: Vec<f32>,
    /// Previous actions entering the tick.
    pub last_actions: Vec<Option<Action>>,
    /// Request pairs, Q-values and greedy actions of the tick.
    pub buffers: DccBuffers,
    /// DAgger: LaCAM's action for every agent this tick (empty otherwise).
    pub labels: Vec<Action>,
}

/// The network in a training world, and whoever decides there: the network (ε-greedy), LaCAM
/// (the network then only supplies hidden states and masks), or the network with LaCAM's
/// labels (DAgger).
pub struct RecorderPlugin {
    network: Arc<DccNetwork>,
    driver: Driver,
}

impl Plugin for RecorderPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let seed = sim.scene().seed;
        let n = sim.instance().agents.starts.len();
        sim.enable_observations();
        if sim.world_mut().get_resource::<CommunicationLog>().is_none() {
            sim.insert_resource(CommunicationLog::default());
        }
        sim.insert_resource(Recorder {
            network: self.network.clone(),
            epsilon: match self.driver {
                Driver::Network { epsilon } => epsilon,
                Driver::Expert { .. } | Driver::Dagger { .. } => 0.0,
            },
            explore: (0..n)
                .map(|i| stream(seed, "dcc.explore", i as u64))
                .collect(),
            hidden_in: vec![0.0; n * HIDDEN],
            hidden: vec![0.0; n * HIDDEN],
            last_actions: vec![None; n],
            buffers: DccBuffers::default(),
            labels: Vec::new(),
        });
        sim.add_systems(SimSystems::Talk, run_recorded_network);
        match self.driver {
            Driver::Network { .. } => {
                sim.add_systems(SimSystems::Decide, choose_recorded_actions);
            }
            Driver::Expert { iterations } => {
                lacam(iterations).build(sim)?;
            }
            Driver::Dagger { iterations } => {
                // LaCAM writes its step first (replanning whenever the agents left its plan),
                // the labels are kept, then the network's choice overwrites the actions.
                lacam(iterations).build(sim)?;
                sim.add_systems(
                    SimSystems::Decide,
                    (keep_expert_labels, choose_recorded_actions)
                        .chain()
                        .after(panofleet_lacam::follow_lacam_plan),
                );
            }
        }
        Ok(())
    }

    fn name(&self) -> &str {
        "RecorderPlugin"
    }
}

/// Talk: the DCC runtime on every agent (decision causal unit, request and reply rounds,
/// Q-values), keeping the states entering and leaving the tick.
pub fn run_recorded_network(
    obs: Res<Observations>,
    index: Res<AgentIndex>,
    parallelism: Res<Parallelism>,
    agents: Query<(&AgentId, &LastAction)>,
    mut recorder: ResMut<Recorder>,
    mut log: ResMut<CommunicationLog>,
) {
    let r = &mut *recorder;
    std::mem::swap(&mut r.hidden_in, &mut r.hidden);
    for (id, last) in &agents {
        r.last_actions[id.0 as usize] = last.0;
    }
    let input = StepInput {
        observations: &obs.data,
        positions: &index.positions,
        neighbour_offsets: &obs.offsets,
        neighbours: &obs.neighbours,
        last_actions: &r.last_actions,
        hidden: &r.hidden_in,
    };
    r.network.select_requests(
        &input,
        CommunicationScope::Causal,
        &parallelism,
        &mut r.buffers,
    );
    log.record(r.buffers.pairs.iter().copied());
    r.network.communicate(&index.positions, &mut r.buffers);
    r.network.q_values(&mut r.buffers);
    r.hidden.clear();
    r.hidden.extend_from_slice(&r.buffers.hidden);
}

/// Decide (DAgger): LaCAM's actions of the tick become the expert labels.
pub fn keep_expert_labels(actions: Res<Actions>, mut recorder: ResMut<Recorder>) {
    recorder.labels.clear();
    recorder.labels.extend_from_slice(&actions.0);
}

/// Decide: greedy, or with probability ε a uniformly random action.
pub fn choose_recorded_actions(mut recorder: ResMut<Recorder>, mut actions: ResMut<Actions>) {
    let r = &mut *recorder;
    for (i, &g) in r.buffers.greedy.iter().enumerate() {
        let mut a = g as usize;
        if r.epsilon > 0.0 {
            let rng = &mut r.explore[i];
            if rng.random::<f32>() < r.epsilon {
                a = rng.random_range(0..ACTIONS as u32) as usize;
            }
        }
        actions.0[i] = Action::from_index(a).expect("five actions");
    }
}

/// The scene policy of a training world: the network being trained, with its driver.
struct TrainingPolicy {
    network: Arc<DccNetwork>,
    driver: Driver,
}

impl PolicyFactory for TrainingPolicy {
    fn name(&self) -> &'static str {
        "DccTraining"
    }

    fn summary(&self) -> &'static str {
        "the DCC network being trained; it, LaCAM or both (DAgger) decide"
    }

    fn needs_observations(&self) -> bool {
        true
    }

    fn plugin(&self, _spec: &PolicySpec, _scene: &Scene) -> Result<Box<dyn Plugin>, SceneError> {
        Ok(Box::new(RecorderPlugin {
            network: self.network.clone(),
            driver: self.driver,
        }))
    }
}

/// Registers [`TrainingPolicy`] in a training world.
struct TrainingPolicies(Arc<DccNetwork>, Driver);

impl Plugin for TrainingPolicies {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        sim.register_policy(TrainingPolicy {
            network: self.0.clone(),
            driver: self.1,
        });
        Ok(())
    }

    fn name(&self) -> &str {
        "TrainingPolicies"
    }
}

/// Plays one episode and records it.
pub fn play_episode(
    network: &Arc<DccNetwork>,
    spec: &EpisodeSpec,
    driver: Driver,
    recorded: Recorded,
    team_limit: usize,
) -> Result<Episode, EpisodeError> {
    let policy = PolicySpec::parse("DccTraining()").expect("policy values parse");
    let mut scene = Scene::from_instance("train", spec.instance.clone(), policy);
    scene.fov = spec.fov;
    scene.seed = spec.seed;
    scene.max_steps = spec.max_steps;
    scene.physics.enabled = false;
    let builder = Sim::builder(scene)
        .add_plugins(panofleet_systems::CorePlugins)
        .add_plugin(TrainingPolicies(network.clone(), driver));
    let mut sim = builder
        .build()
        .map_err(|e| EpisodeError::Build(e.to_string()))?;
    let n = spec.instance.agents.starts.len();
    let who: Vec<usize> = match recorded {
        Recorded::AgentZero => vec![0],
        Recorded::All => (0..n).collect(),
    };
    let mut steps: Vec<Vec<TeamStep>> = vec![Vec::new(); who.len()];
    let mut ticks = 0;
    while sim.tick() {
        ticks += 1;
        let world = sim.world();
        let rec = world.resource::<Recorder>();
        let obs = world.resource::<Observations>();
        let index = world.resource::<AgentIndex>();
        let actions = world.resource::<Actions>();
        let outcome = world.resource::<StepOutcome>();
        let view = TickView {
            fov: spec.fov,
            observations: &obs.data,
            hidden: &rec.hidden_in,
            last_actions: &rec.last_actions,
            positions: &index.positions,
            pairs: &rec.buffers.pairs,
            actions: &actions.0,
            rewards: &outcome.rewards,
        };
        for (k, &a) in who.iter().enumerate() {
            steps[k].push(view.team(a, team_limit, rec.labels.get(a).copied()));
        }
    }
    let state = sim.episode();
    Ok(Episode {
        setting: spec.setting,
        steps,
        solved: state.solved,
        ticks,
        pairs: sim.resource::<CommunicationLog>().total_pairs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CurriculumConfig;
    use panofleet_dcc::DccWeights;

    fn network(fov: u32) -> Arc<DccNetwork> {
        Arc::new(DccNetwork::new(&DccWeights::random(fov, 1).unwrap()).unwrap())
    }

    #[test]
    fn expert_episodes_follow_lacam_to_the_goals_and_record_every_agent() {
        let c = Curriculum::new(CurriculumConfig::default());
        let spec = draw_episode(&c, 3, 0, 3, 64).unwrap();
        let ep = play_episode(
            &network(3),
            &spec,
            Driver::Expert { iterations: 10_000 },
            Recorded::All,
            8,
        )
        .unwrap();
        assert!(ep.solved, "LaCAM solves a 2-agent 10x10 instance");
        assert_eq!(ep.steps.len(), 2);
        assert_eq!(ep.steps[0].len(), ep.ticks as usize);
        // The last tick is the one that completes the instance: the finish reward.
        assert_eq!(ep.steps[0].last().unwrap().reward, 3.0);
        for s in &ep.steps[1] {
            assert_eq!(s.observations.len(), s.members() * 54);
            assert!(s.members() >= 1);
        }
    }

    #[test]
    fn actor_episodes_are_reproducible_for_a_seed() {
        let c = Curriculum::new(CurriculumConfig::default());
        let spec = draw_episode(&c, 5, 7, 5, 32).unwrap();
        let net = network(5);
        let a = play_episode(
            &net,
            &spec,
            Driver::Network { epsilon: 0.3 },
            Recorded::AgentZero,
            8,
        )
        .unwrap();
        let b = play_episode(
            &net,
            &spec,
            Driver::Network { epsilon: 0.3 },
            Recorded::AgentZero,
            8,
        )
        .unwrap();
        assert_eq!(a.steps, b.steps);
        assert_eq!(a.steps.len(), 1);
        assert_eq!(a.steps[0].len(), a.ticks as usize);
    }

    #[test]
    fn dagger_episodes_are_played_by_the_network_and_labelled_by_lacam_from_where_agents_stand() {
        let mut c = Curriculum::new(CurriculumConfig::default());
        c.open_all(6, 15);
        let spec = draw_episode(&c, 11, 3, 3, 48).unwrap();
        let net = network(3);
        let dagger = play_episode(
            &net,
            &spec,
            Driver::Dagger { iterations: 10_000 },
            Recorded::All,
            8,
        )
        .unwrap();
        let greedy = play_episode(
            &net,
            &spec,
            Driver::Network { epsilon: 0.0 },
            Recorded::All,
            8,
        )
        .unwrap();
        // The network drives: the same moves as the plain greedy episode.
        let taken = |e: &Episode| -> Vec<u8> {
            e.steps
                .iter()
                .flat_map(|s| s.iter().map(|t| t.action))
                .collect()
        };
        assert_eq!(taken(&dagger), taken(&greedy));
        // LaCAM labels them, and a random network often disagrees with it.
        let disagree = dagger
            .steps
            .iter()
            .flatten()
            .filter(|t| t.expert != t.action)
            .count();
        assert!(disagree > 0, "labels are LaCAM's, not the actions taken");
        assert!(greedy.steps.iter().flatten().all(|t| t.expert == t.action));
        // At the first tick LaCAM plans from the starts: its labels are the expert episode's
        // first moves.
        let expert = play_episode(
            &net,
            &spec,
            Driver::Expert { iterations: 10_000 },
            Recorded::All,
            8,
        )
        .unwrap();
        for (d, e) in dagger.steps.iter().zip(&expert.steps) {
            assert_eq!(d[0].expert, e[0].action);
        }
    }
}
