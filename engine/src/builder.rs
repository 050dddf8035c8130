//! Building a simulation: the `Plugin` trait and plugin groups (a group's members dropped or
//! replaced by type in a `PluginSet`), the `PolicyFactory` that turns a scene's
//! `policy: Name(...)` into the plugin deciding actions (with its `PolicyContext` and
//! `PolicyRefusal`), and the `SimBuilder` that runs them: a world from a scene, the plugins'
//! systems and resources, then the tick schedule. One file because the plugin API and the
//! builder name each other (a plugin builds into the builder, the builder runs plugins), as
//! bevy_app's App and Plugin do.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleConfigs;
use bevy_ecs::system::ScheduleSystem;

use crate::components::*;
use crate::fov::Fov;
use crate::grid::Action;
use crate::motion::MotionSegment;
use crate::resources::*;
use crate::scene::{Instance, PolicySpec, Scene, SceneError};
use crate::schedule::{PolicyClockSystems, SimSystems, tick_schedule};
use crate::sim::{AgentBundle, Sim};
use crate::sync::{self, PolicyTiming, scene_obstacles};

/// Something that could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene is wrong.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A plugin refused to build.
    #[error("plugin `{plugin}`: {message}")]
    Plugin {
        /// Plugin name.
        plugin: String,
        /// What went wrong.
        message: String,
    },
    /// The schedule is inconsistent (e.g. two systems with conflicting access and no order).
    #[error("the tick schedule cannot be built: {0}")]
    Schedule(String),
}

// Plugins and plugin groups.

/// A unit of functionality: adds systems and resources to a world being built.
///
/// A new policy or capability is a plugin; the engine never has to change for it.
pub trait Plugin: std::any::Any {
    /// Adds systems (into [`SimSystems`] sets), resources and policy factories.
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError>;

    /// A name for error messages and duplicate detection.
    fn name(&self) -> &str {
        std::any::type_name::<Self>()
    }
}

/// A set of plugins added together.
pub trait PluginGroup {
    /// The plugins, in the order they build.
    fn plugins(self) -> Vec<Box<dyn Plugin>>;

    /// The group as a [`PluginSet`], to drop or replace members
    /// (`DefaultPlugins.set().without::<CapturePlugin>()`).
    fn set(self) -> PluginSet
    where
        Self: Sized,
    {
        PluginSet(self.plugins())
    }
}

/// The members of a plugin group, in build order, with members dropped or replaced by type.
pub struct PluginSet(Vec<Box<dyn Plugin>>);

impl PluginSet {
    fn position<P: Plugin>(&self) -> Option<usize> {
        let id = std::any::TypeId::of::<P>();
        self.0
            .iter()
            .position(|p| (&**p as &dyn std::any::Any).type_id() == id)
    }

    fn member<P: Plugin>(&self) -> usize {
        self.position::<P>().unwrap_or_else(|| {
            panic!(
                "{} is not a member of this plugin set",
                std::any::type_name::<P>()
            )
        })
    }

    /// Whether `P` is a member.
    pub fn contains<P: Plugin>(&self) -> bool {
        self.position::<P>().is_some()
    }

    /// The set without its member of type `P`.
    ///
    /// # Panics
    /// When no member has type `P` (a mistake in the code that builds the set).
    pub fn without<P: Plugin>(mut self) -> Self {
        let i = self.member::<P>();
        self.0.remove(i);
        self
    }

    /// The set with its member of type `P` replaced by `plugin`, in the same place.
    ///
    /// # Panics
    /// When no member has type `P`.
    pub fn replace<P: Plugin>(mut self, plugin: impl Plugin) -> Self {
        let i = self.member::<P>();
        self.0[i] = Box::new(plugin);
        self
    }
}

impl PluginGroup for PluginSet {
    fn plugins(self) -> Vec<Box<dyn Plugin>> {
        self.0
    }
}

// Policies: the factories scenes name.

/// The facts of the world a policy is built for that its settings may be checked against
/// before any world exists (so that `panofleet bench` checks every policy × FOV up front).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyContext {
    /// The scene's field of view.
    pub fov: Fov,
    /// The folder relative paths in the policy's settings start from (the scene file's).
    pub base_dir: PathBuf,
}

impl PolicyContext {
    /// The context of `scene`.
    pub fn of(scene: &Scene) -> Self {
        Self {
            fov: scene.fov,
            base_dir: scene.base_dir(),
        }
    }

    /// A path from the settings, resolved relative to [`PolicyContext::base_dir`].
    pub fn resolve_path(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }
}

/// Why a policy refuses its settings: what is wrong and how to fix it. In a scene it becomes
/// an error located at the `policy` field; in `panofleet bench`, an error of `--policy`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{message}; {fix}")]
pub struct PolicyRefusal {
    /// What is wrong.
    pub message: String,
    /// How to fix it.
    pub fix: String,
}

impl PolicyRefusal {
    /// A refusal.
    pub fn new(message: impl Into<String>, fix: impl Into<String>) -> Self {
        Self {
            message: message.into(),
            fix: fix.into(),
        }
    }

    /// Settings that do not parse as the policy's (`name` is the variant, `example` a
    /// correct value).
    pub fn bad_settings(name: &str, error: &ron::error::SpannedError, example: &str) -> Self {
        Self::new(
            format!("bad {name} settings: {}", error.code),
            format!("write {example}"),
        )
    }
}

/// Turns the `policy:` entry of a scene into the plugin that runs that policy.
pub trait PolicyFactory: Send + Sync + 'static {
    /// The variant name used in scene files, e.g. `Greedy` (matched case-insensitively, so
    /// the CLI may write `greedy`).
    fn name(&self) -> &'static str;

    /// One line describing the policy (for `--help` and error messages).
    fn summary(&self) -> &'static str;

    /// Whether the policy reads the observation buffer (turns the Sense stage on).
    fn needs_observations(&self) -> bool {
        false
    }

    /// The plugin for these settings in a world with these facts, or why the settings cannot
    /// work there.
    fn plugin(
        &self,
        spec: &PolicySpec,
        context: &PolicyContext,
    ) -> Result<Box<dyn Plugin>, PolicyRefusal>;

    /// Checks the settings against the facts without a world (by default: builds the plugin
    /// and drops it).
    fn validate(&self, spec: &PolicySpec, context: &PolicyContext) -> Result<(), PolicyRefusal> {
        self.plugin(spec, context).map(drop)
    }
}

// The builder.

/// Builds a [`Sim`] from a scene and plugins.
pub struct SimBuilder {
    world: World,
    schedule: Schedule,
    scene: Scene,
    instance: Option<Instance>,
    pending: Vec<Box<dyn Plugin>>,
    built: Vec<String>,
    policies: BTreeMap<String, Box<dyn PolicyFactory>>,
    threads: usize,
    observations: bool,
    neighbour_lists: bool,
}

impl SimBuilder {
    /// A builder for `scene`.
    pub fn new(scene: Scene) -> Self {
        Self {
            world: World::new(),
            schedule: tick_schedule(),
            scene,
            instance: None,
            pending: Vec::new(),
            built: Vec::new(),
            policies: BTreeMap::new(),
            threads: 1,
            observations: false,
            neighbour_lists: false,
        }
    }

    /// Adds a plugin (built when [`SimBuilder::build`] runs).
    pub fn add_plugin(mut self, plugin: impl Plugin) -> Self {
        self.pending.push(Box::new(plugin));
        self
    }

    /// Adds a group of plugins.
    pub fn add_plugins(mut self, group: impl PluginGroup) -> Self {
        self.pending.extend(group.plugins());
        self
    }

    /// Threads for the data-parallel work inside systems (1 = serial). Results do not depend
    /// on it.
    pub fn threads(mut self, threads: usize) -> Self {
        self.threads = threads.max(1);
        self
    }

    /// The scene being built.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The resolved map and agents (available while plugins build).
    pub fn instance(&self) -> &Instance {
        self.instance
            .as_ref()
            .expect("the instance is resolved before plugins build")
    }

    /// The world being built (its derived indexes — grid, agent index, goal distances — are
    /// filled before plugins build).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world being built.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Adds systems to a stage.
    pub fn add_systems<M>(
        &mut self,
        set: SimSystems,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        let configs: ScheduleConfigs<ScheduleSystem> = systems.into_configs();
        self.schedule.add_systems(configs.in_set(set));
        self
    }

    /// Inserts a resource.
    pub fn insert_resource<R: Resource>(&mut self, resource: R) -> &mut Self {
        self.world.insert_resource(resource);
        self
    }

    /// Makes a policy available to scenes, in the builder's chain:
    /// `Sim::builder(scene).add_plugins(CorePlugins).policy(MyPolicy).build()` (plugins that
    /// bring a policy call [`Self::register_policy`] from their `build`).
    pub fn policy(mut self, factory: impl PolicyFactory) -> Self {
        self.register_policy(factory);
        self
    }

    /// Makes a policy available to scenes.
    pub fn register_policy(&mut self, factory: impl PolicyFactory) -> &mut Self {
        self.register_boxed_policy(Box::new(factory))
    }

    /// Makes a boxed policy factory available to scenes.
    pub fn register_boxed_policy(&mut self, factory: Box<dyn PolicyFactory>) -> &mut Self {
        self.policies
            .insert(factory.name().to_ascii_lowercase(), factory);
        self
    }

    /// Registers a message type (double-buffered, updated at the start of every tick).
    pub fn add_message<M: bevy_ecs::message::Message>(&mut self) -> &mut Self {
        bevy_ecs::message::MessageRegistry::register_message::<M>(&mut self.world);
        self
    }

    /// Turns the observation builder on (whenever in the build it is asked for).
    pub fn enable_observations(&mut self) -> &mut Self {
        self.observations = true;
        self
    }

    /// Turns the observation builder on with each agent's neighbour list (the agents in its
    /// window), for policies that talk to their neighbours.
    pub fn enable_neighbour_lists(&mut self) -> &mut Self {
        self.observations = true;
        self.neighbour_lists = true;
        self
    }

    fn build_plugin(&mut self, plugin: Box<dyn Plugin>) -> Result<(), SimError> {
        let name = plugin.name().to_string();
        if self.built.contains(&name) {
            return Err(SimError::Plugin {
                plugin: name,
                message: "added twice".into(),
            });
        }
        plugin.build(self)?;
        self.built.push(name);
        Ok(())
    }

    /// Resolves the scene, spawns its entities, builds every plugin and the policy, and
    /// checks the schedule.
    pub fn build(mut self) -> Result<Sim, SimError> {
        let instance = self.scene.instance()?;
        self.spawn(&instance);
        self.instance = Some(instance);
        self.schedule
            .add_systems(sync::start_policy_clock.in_set(PolicyClockSystems::Start));
        self.schedule
            .add_systems(sync::stop_policy_clock.in_set(PolicyClockSystems::Stop));
        // The derived indexes first, so that every other plugin can read them while it builds.
        let map = self.instance().map.clone();
        sync::install_sync(&mut self.world, &mut self.schedule, &map);
        for plugin in std::mem::take(&mut self.pending) {
            self.build_plugin(plugin)?;
        }
        let spec = self.scene.policy.clone();
        let key = spec.name.to_ascii_lowercase();
        let Some(factory) = self.policies.remove(&key) else {
            let known: Vec<&str> = self.policies.values().map(|p| p.name()).collect();
            return Err(self
                .scene
                .error(
                    "policy",
                    format!("unknown policy `{}`", spec.name),
                    format!("use one of: {}", known.join(", ")),
                )
                .into());
        };
        if factory.needs_observations() {
            self.enable_observations();
        }
        let plugin = factory
            .plugin(&spec, &PolicyContext::of(&self.scene))
            .map_err(|r| self.scene.error("policy", r.message, r.fix))?;
        self.build_plugin(plugin)?;
        if self.observations
            && let Some(mut c) = self.world.get_resource_mut::<ObservationConfig>()
        {
            c.enabled = true;
            c.neighbour_lists = self.neighbour_lists;
        }
        self.schedule
            .initialize(&mut self.world)
            .map_err(|e| SimError::Schedule(format!("{e:?}")))?;
        // Plugins may have changed the world while building.
        sync::sync_indexes(&mut self.world);
        Ok(Sim {
            world: self.world,
            schedule: self.schedule,
            policy: factory.name(),
            indexes: None,
        })
    }

    fn spawn(&mut self, instance: &Instance) {
        let scene = &self.scene;
        let n = instance.agents.starts.len();
        let world_cfg = WorldConfig {
            cell_size: scene.cell_size,
            rows: instance.map.height(),
            room_height: scene.room_height,
        };
        let obstacles = scene_obstacles(scene, instance);
        let w = &mut self.world;
        w.insert_resource(ObstacleEpoch::default());
        w.insert_resource(world_cfg);
        w.insert_resource(EpisodeConfig {
            max_steps: scene.max_steps,
            end: scene.end,
            rewards: scene.rewards,
        });
        w.insert_resource(EpisodeState::default());
        w.insert_resource(SimClock {
            tick_ns: (scene.tick_seconds * 1e9).round() as u64,
            time_ns: 0,
        });
        w.insert_resource(SeedConfig(scene.seed));
        w.insert_resource(Parallelism::with_threads(self.threads));
        w.insert_resource(Actions(vec![Action::Stay; n]));
        w.insert_resource(StepOutcome::default());
        w.insert_resource(PolicyTiming::default());
        w.spawn_batch(obstacles);
        let body = RobotBody {
            radius: scene.robot.radius,
            height: scene.robot.height,
        };
        let bundles: Vec<AgentBundle> = (0..n)
            .map(|i| {
                let start = instance.agents.starts[i];
                AgentBundle {
                    id: AgentId(i as u32),
                    pos: GridPos(start),
                    goal: Goal(instance.agents.goals[i]),
                    last_action: LastAction(None),
                    stats: EpisodeStats {
                        arrived_at: (start == instance.agents.goals[i]).then_some(0),
                        ..Default::default()
                    },
                    body,
                    pose: Pose {
                        position: world_cfg.cell_center(start),
                        heading: 0.0,
                    },
                    velocity: Velocity::default(),
                    motion: MotionSegment::rest(Pose {
                        position: world_cfg.cell_center(start),
                        heading: 0.0,
                    }),
                }
            })
            .collect();
        w.spawn_batch(bundles);
    }
}

impl Sim {
    /// Starts building a sim for `scene`.
    pub fn builder(scene: Scene) -> SimBuilder {
        SimBuilder::new(scene)
    }
}
