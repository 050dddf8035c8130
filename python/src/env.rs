//! The grid environment behind `panofleet.ParallelEnv`, the Gymnasium views and the vector
//! environment: one scene's world whose actions come from Python, observations built for the
//! state each step leaves; `on_target="restart"` is the engine's lifelong goals
//! (`goals: Lifelong`).

use bevy_ecs::prelude::*;
use panofleet::prelude::*;
use panofleet::systems::observation::{Observations, observe_between_ticks};

/// The actions Python chose for the next tick, one per agent id.
#[derive(Resource, Default)]
pub struct ExternalActions(pub Vec<Action>);

/// `External()`: the policy of an environment, whose actions are set between ticks by the
/// caller (never named in a scene file: the environment puts it in place of the scene's own).
pub struct ExternalPolicy;

struct ExternalPlugin;

impl Plugin for ExternalPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let n = sim.instance().agents.starts.len();
        sim.insert_resource(ExternalActions(vec![Action::Stay; n]));
        sim.add_systems(SimSystems::Decide, play_external_actions);
        Ok(())
    }

    fn name(&self) -> &str {
        "ExternalPlugin"
    }
}

fn play_external_actions(external: Res<ExternalActions>, mut actions: ResMut<Actions>) {
    actions.0.copy_from_slice(&external.0);
}

impl PolicyFactory for ExternalPolicy {
    fn name(&self) -> &'static str {
        "External"
    }

    fn summary(&self) -> &'static str {
        "the actions the Python caller sets before each tick"
    }

    fn plugin(
        &self,
        _spec: &PolicySpec,
        _context: &PolicyContext,
    ) -> Result<Box<dyn Plugin>, PolicyRefusal> {
        Ok(Box::new(ExternalPlugin))
    }
}

/// What the observation array holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// The DCC planes: agents × 6 × l × l bytes (other agents, obstacles, the four closer
    /// moves up, down, left, right).
    Dcc,
    /// POGEMA's default: agents × 3 × l × l floats (obstacles with the outside blocked,
    /// agents including the observer, the goal projected onto the window's border).
    Pogema,
}

impl Layout {
    /// Parses `"dcc"` or `"pogema"`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "dcc" => Ok(Self::Dcc),
            "pogema" => Ok(Self::Pogema),
            other => Err(format!(
                "observation `{other}`: use \"dcc\" (6 planes, uint8) or \"pogema\" (3 planes, float32)"
            )),
        }
    }
}

/// The state one step left, as flat arrays (agent-major).
#[derive(Clone, Debug, Default)]
pub struct StepArrays {
    /// Observations: agents × planes × l × l, bytes (DCC) or little-endian f32 (POGEMA).
    pub observations: Vec<u8>,
    /// Reward of each agent for the last step (0 after a reset).
    pub rewards: Vec<f32>,
    /// Whether each agent's move was reverted by the grid rules in the last step.
    pub collided: Vec<u8>,
    /// Whether each agent stands on its goal.
    pub on_goal: Vec<u8>,
    /// Goals each agent reached in the last step (lifelong: 0 or 1; one-shot: arrivals).
    pub reached: Vec<u8>,
}

/// One world stepped by its caller.
pub struct GridEnv {
    template: Scene,
    threads: usize,
    layout: Layout,
    base_seed: u64,
    episodes: u64,
    sim: Option<Sim>,
    arrays: StepArrays,
    reached_before: Vec<u32>,
    /// Sum of each agent's rewards over the episode.
    pub returns: Vec<f32>,
}

impl GridEnv {
    /// An environment for `scene` (its policy replaced by the caller's actions). `lifelong`
    /// hands an agent a new goal as it reaches one (the episode then runs its tick budget).
    pub fn new(
        mut scene: Scene,
        layout: Layout,
        lifelong: bool,
        threads: usize,
    ) -> Result<Self, String> {
        panofleet::engine::limits::check_threads("threads", threads)?;
        scene.policy = PolicySpec::parse("External()")?;
        if lifelong {
            // The engine's lifelong goals (systems::goals): a new goal on every arrival.
            scene.goals = GoalSource::Lifelong;
            scene.end = EpisodeEnd::TickBudget;
            scene.validate_settings().map_err(|e| e.to_string())?;
        }
        let base_seed = scene.seed;
        let mut env = Self {
            template: scene,
            threads,
            layout,
            base_seed,
            episodes: 0,
            sim: None,
            arrays: StepArrays::default(),
            reached_before: Vec::new(),
            returns: Vec::new(),
        };
        // Built once here so that a scene the engine refuses fails at construction; the
        // first reset without a seed then plays this same seed.
        env.reset(None)?;
        env.episodes = 0;
        Ok(env)
    }

    /// Starts an episode: with `seed`, the scene's seed becomes `seed` and later resets
    /// without one count on from it (seed + 1, + 2, …); without, the next seed in that count.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), String> {
        if let Some(s) = seed {
            self.base_seed = s;
            self.episodes = 0;
        }
        let mut scene = self.template.clone();
        scene.seed = self.base_seed.wrapping_add(self.episodes);
        self.episodes += 1;
        let sim = Sim::builder(scene.clone())
            .add_plugins(panofleet::DefaultPlugins)
            .policy(ExternalPolicy)
            .threads(self.threads)
            .build()
            .map_err(|e| e.to_string())?;
        self.sim = Some(sim);
        let n = self.num_agents();
        self.reached_before = vec![0; n];
        self.returns = vec![0.0; n];
        self.arrays.rewards = vec![0.0; n];
        self.arrays.collided = vec![0; n];
        self.arrays.reached = vec![0; n];
        self.observe()
    }

    /// The world.
    pub fn sim(&mut self) -> &mut Sim {
        self.sim.as_mut().expect("built in new")
    }

    /// The world, read-only.
    pub fn sim_ref(&self) -> &Sim {
        self.sim.as_ref().expect("built in new")
    }

    /// Agents in the world.
    pub fn num_agents(&self) -> usize {
        self.sim_ref().resource::<Actions>().0.len()
    }

    /// Observation window side l.
    pub fn side(&self) -> usize {
        self.template.fov.side() as usize
    }

    /// The observation layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Whether goals are handed out anew as agents reach them (the scene's, or set by `new`).
    pub fn lifelong(&self) -> bool {
        self.template.goals == GoalSource::Lifelong
    }

    /// What the last step (or reset) left.
    pub fn arrays(&self) -> &StepArrays {
        &self.arrays
    }

    /// The episode's state.
    pub fn episode(&self) -> EpisodeState {
        self.sim_ref().episode()
    }

    /// Whether the last step solved the episode (every agent on its goal at once; never in
    /// lifelong mode).
    pub fn terminated(&self) -> bool {
        let ep = self.episode();
        ep.done && (ep.solved || ep.target_reached)
    }

    /// Whether the episode ran out of ticks without being solved.
    pub fn truncated(&self) -> bool {
        let ep = self.episode();
        ep.done && !(ep.solved || ep.target_reached)
    }

    /// Plays one joint action (action indices 0 up, 1 down, 2 left, 3 right, 4 stay).
    pub fn step(&mut self, actions: &[u8]) -> Result<(), String> {
        let n = self.num_agents();
        if actions.len() != n {
            return Err(format!(
                "{} actions for {n} agents: give one action per agent (0 up, 1 down, 2 left, 3 right, 4 stay)",
                actions.len()
            ));
        }
        if self.episode().done {
            return Err("the episode is over: call reset() before stepping again".into());
        }
        let mut chosen = Vec::with_capacity(n);
        for (i, &a) in actions.iter().enumerate() {
            chosen.push(Action::from_index(a as usize).ok_or_else(|| {
                format!(
                    "action {a} of agent {i}: actions are 0 up, 1 down, 2 left, 3 right, 4 stay"
                )
            })?);
        }
        let sim = self.sim.as_mut().expect("built in new");
        sim.world_mut().resource_mut::<ExternalActions>().0 = chosen;
        sim.tick();
        let outcome = sim.resource::<StepOutcome>();
        for (i, r) in outcome.rewards.iter().enumerate() {
            self.arrays.rewards[i] = *r;
            self.returns[i] += *r;
            self.arrays.collided[i] = outcome.reverted[i] as u8;
        }
        let mut reached = vec![0u32; n];
        let mut q = sim.world_mut().query::<(&AgentId, &EpisodeStats)>();
        for (id, stats) in q.iter(sim.world()) {
            reached[id.0 as usize] = stats.goals_reached;
        }
        for ((out, now), before) in self
            .arrays
            .reached
            .iter_mut()
            .zip(&reached)
            .zip(&self.reached_before)
        {
            *out = now.saturating_sub(*before).min(255) as u8;
        }
        self.reached_before = reached;
        self.observe()
    }

    /// Puts back the rewards and collisions of the step that ended an episode, after the
    /// autoreset that followed it cleared them (the vector environment's same-step reset).
    pub fn set_step_outcome(&mut self, rewards: Vec<f32>, collided: Vec<u8>) {
        self.arrays.rewards = rewards;
        self.arrays.collided = collided;
    }

    /// Builds the observations of the state the world is in.
    fn observe(&mut self) -> Result<(), String> {
        let layout = self.layout;
        let l = self.side();
        let sim = self.sim.as_mut().expect("built");
        match layout {
            Layout::Dcc => {
                observe_between_ticks(sim)?;
                let obs = sim.resource::<Observations>();
                self.arrays.observations.clear();
                self.arrays.observations.extend_from_slice(&obs.data);
            }
            Layout::Pogema => {
                sim.refresh_indexes();
                let map = &sim.resource::<OccupancyGrid>().map;
                let index = sim.resource::<AgentIndex>();
                pogema_observations(map, index, l, &mut self.arrays.observations);
            }
        }
        let index = sim.resource::<AgentIndex>();
        self.arrays.on_goal.clear();
        self.arrays.on_goal.extend(
            index
                .positions
                .iter()
                .zip(&index.goals)
                .map(|(p, g)| (p == g) as u8),
        );
        Ok(())
    }

    /// The whole world as planes of the map's size: blocked cells, agents (id + 1, 0 for
    /// none, as u32), goals (how many agents have their goal there).
    pub fn state(&mut self) -> (usize, usize, Vec<u8>, Vec<u32>, Vec<u32>) {
        let sim = self.sim();
        sim.refresh_indexes();
        let map = &sim.resource::<OccupancyGrid>().map;
        let index = sim.resource::<AgentIndex>();
        let (h, w) = (map.height() as usize, map.width() as usize);
        let blocked = map.blocked().iter().map(|b| *b as u8).collect();
        let mut agents = vec![0u32; h * w];
        let mut goals = vec![0u32; h * w];
        for (i, (p, g)) in index.positions.iter().zip(&index.goals).enumerate() {
            if map.contains(*p) {
                agents[map.index(*p)] = i as u32 + 1;
            }
            if map.contains(*g) {
                goals[map.index(*g)] += 1;
            }
        }
        (h, w, blocked, agents, goals)
    }
}

/// POGEMA's default observation (obstacles, agents, projected target; f32 planes): the
/// outside of the map reads as blocked, the agents plane includes the observer, and the goal
/// is marked at its offset clamped to the window.
fn pogema_observations(map: &GridMap, index: &AgentIndex, l: usize, out: &mut Vec<u8>) {
    let n = index.positions.len();
    let r = (l / 2) as i32;
    let plane = l * l;
    // Written straight as little-endian f32 bytes: 0.0 is four zero bytes.
    out.clear();
    out.resize(n * 3 * plane * 4, 0);
    let one = 1.0f32.to_le_bytes();
    let mut set = |k: usize| out[k * 4..k * 4 + 4].copy_from_slice(&one);
    for (i, (p, g)) in index.positions.iter().zip(&index.goals).enumerate() {
        let base = i * 3 * plane;
        for dr in -r..=r {
            for dc in -r..=r {
                let c = Cell::new(p.row + dr, p.col + dc);
                let k = ((dr + r) as usize) * l + (dc + r) as usize;
                if !map.contains(c) || map.is_blocked(c) {
                    set(base + k);
                } else if index.cell_agent[map.index(c)] != AgentIndex::NONE {
                    set(base + plane + k);
                }
            }
        }
        let dr = (g.row - p.row).clamp(-r, r);
        let dc = (g.col - p.col).clamp(-r, r);
        set(base + 2 * plane + ((dr + r) as usize) * l + (dc + r) as usize);
    }
}
