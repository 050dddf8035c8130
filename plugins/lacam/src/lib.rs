//! The LaCAM policy: plans the whole instance with LaCAM (Okumura, AAAI 2023) and LaCAM*
//! refinement (IJCAI 2023) in its first Decide call, then replays the plan one configuration
//! per tick through the engine's step rules. `policy: Lacam()` in scenes, with settings such
//! as `Lacam(refine: false)` or `Lacam(iterations: 50000, lns_iterations: 1000)`. With
//! `refine` (the default) the first solution is improved by LaCAM* and then by a large
//! neighbourhood search ([`refine()`]); both keep the best solution.
//!
//! Budgets count search iterations, so results are the same on every machine; the optional
//! `time_limit` (seconds) is a wall-clock cap and makes them machine-dependent. Without a
//! solution within budget the policy falls back to PIBT per tick and says so in
//! [`LacamReport`]. When the agents are not where the plan says (an obstacle moved, another
//! system moved an agent) or some agent's goal changed (lifelong MAPF: a fleet hands out new
//! goals between ticks) it plans again from where they are, with the same budget.

pub mod guide;
pub mod plan;
pub mod refine;
pub mod search;

use std::sync::Arc;
use std::time::Duration;

use bevy_ecs::prelude::*;
use panofleet_dcc::network::DccNetwork;
use panofleet_engine::prelude::*;
use panofleet_pibt::{ActionOrdering, GridGraph, PibtStepper, PlanningProblem};
use panofleet_systems::communication::CommunicationLog;
use serde::{Deserialize, Serialize};

pub use guide::{DccGuide, GuideCounts};
pub use plan::{Plan, edge_cost};
pub use refine::{RefineConfig, RefineStats, refine};
pub use search::{NodeGuide, SearchConfig, SearchOutcome, StopReason, solve, solve_guided};

/// `guide: Dcc(...)` in `Lacam(...)`: the DCC network steering the configuration generator
/// (read with `PolicySpec::settings_with_bare`, so a bare `Dcc` is `Dcc()`).
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(rename = "Dcc", deny_unknown_fields, default)]
pub struct GuideSettings {
    /// Safetensors file (relative to the scene file's folder); default: the shipped
    /// `plugins/dcc/weights/fov{l}.safetensors` for the scene's fov.
    #[serde(deserialize_with = "present")]
    pub weights: Option<String>,
    /// How Q-values become action orders: `Sorted` (default) or `Sampled(temperature: t)`.
    pub ordering: ActionOrdering,
    /// Network queries (guided search nodes) per search (default 1000); later nodes are
    /// ranked by distance, as in plain LaCAM.
    pub nodes: u64,
    /// `patience: k` (default none, as published): along a search path, an agent off its goal
    /// that has not come closer to it than ever before for k steps ranks its cells by
    /// distance, as plain LaCAM does, until it does (the shield's `patience`, in the search).
    #[serde(deserialize_with = "present")]
    pub patience: Option<u32>,
}

impl Default for GuideSettings {
    fn default() -> Self {
        Self {
            weights: None,
            ordering: ActionOrdering::Sorted,
            nodes: 1000,
            patience: None,
        }
    }
}

/// A field that is written is `Some` (`weights: "w.safetensors"`, not `Some("…")`).
fn present<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// Settings as written in a scene: `policy: Lacam()`, every field optional.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(rename = "Lacam", deny_unknown_fields, default)]
pub struct LacamSettings {
    /// Keep improving the first solution with LaCAM* (default true).
    pub refine: bool,
    /// Search iterations allowed to find the first solution (default 200 000).
    pub iterations: u64,
    /// Further LaCAM* iterations after the first solution (default 2 000).
    pub refine_iterations: u64,
    /// Large-neighbourhood-search rounds on the best solution after LaCAM* (default 300; 0
    /// turns it off).
    pub lns_iterations: u64,
    /// Agents replanned together in one such round (default 8).
    pub lns_group: usize,
    /// Cap on the space-time A* states the rounds expand in total (default 20 000 000; a
    /// deterministic bound on refinement time for very large instances).
    pub lns_expansions: u64,
    /// Optional wall-clock cap on planning, seconds. Results then depend on the machine.
    pub time_limit: Option<f64>,
    /// The corridor swap technique of LaCAM* in the PIBT generator (default true).
    pub swap: bool,
    /// Cap on the search's stored configurations, MiB (default 512).
    pub memory_limit_mb: u64,
    /// The DCC network as the configuration generator's guide (`guide: Dcc`, CS-PIBT inside
    /// the search; default none: PIBT's distance ranking).
    #[serde(deserialize_with = "present")]
    pub guide: Option<GuideSettings>,
}

impl Default for LacamSettings {
    fn default() -> Self {
        let d = SearchConfig::default();
        Self {
            refine: d.refine,
            iterations: d.iterations,
            refine_iterations: d.refine_iterations,
            lns_iterations: d.lns.iterations,
            lns_group: d.lns.group,
            lns_expansions: d.lns.expansions,
            time_limit: None,
            swap: d.swap,
            memory_limit_mb: d.memory_limit >> 20,
            guide: None,
        }
    }
}

impl LacamSettings {
    /// The search limits these settings stand for.
    pub fn search_config(&self) -> SearchConfig {
        SearchConfig {
            refine: self.refine,
            iterations: self.iterations,
            refine_iterations: self.refine_iterations,
            time_limit: self.time_limit.map(Duration::from_secs_f64),
            swap: self.swap,
            memory_limit: self.memory_limit_mb.saturating_mul(1 << 20),
            lns: RefineConfig {
                iterations: self.lns_iterations,
                group: self.lns_group,
                expansions: self.lns_expansions,
            },
            ..SearchConfig::default()
        }
    }

    /// Checks the values; the error says which field and what to write.
    fn check(&self) -> Result<(), (String, String)> {
        if self.iterations == 0 {
            return Err((
                "iterations must be at least 1".into(),
                "write e.g. `Lacam(iterations: 200000)`".into(),
            ));
        }
        if let Some(t) = self.time_limit
            && !(t.is_finite() && t > 0.0)
        {
            return Err((
                format!("time_limit must be a positive number of seconds, found {t}"),
                "write e.g. `Lacam(time_limit: 2.5)` or leave it out".into(),
            ));
        }
        if self.lns_group == 0 {
            return Err((
                "lns_group must be at least 1".into(),
                "write e.g. `Lacam(lns_group: 8)`".into(),
            ));
        }
        if self.memory_limit_mb == 0 {
            return Err((
                "memory_limit_mb must be at least 1".into(),
                "write e.g. `Lacam(memory_limit_mb: 512)`".into(),
            ));
        }
        if let Some(guide) = &self.guide {
            guide
                .ordering
                .check()
                .map_err(|(m, f)| (format!("guide: Dcc(...): {m}"), f))?;
            if guide.nodes == 0 {
                return Err((
                    "guide: Dcc(nodes: 0) would never query the network".into(),
                    "write e.g. `guide: Dcc(nodes: 1000)`, or leave `guide` out".into(),
                ));
            }
            if guide.patience == Some(0) {
                return Err((
                    "guide: Dcc(patience: 0) would never let the network steer; patience must be at least 1".into(),
                    "write e.g. `guide: Dcc(patience: 4)`, or leave `patience` out".into(),
                ));
            }
        }
        Ok(())
    }
}

/// Registers `Lacam` for scene files.
pub struct LacamPolicy;

impl PolicyFactory for LacamPolicy {
    fn name(&self) -> &'static str {
        "Lacam"
    }

    fn summary(&self) -> &'static str {
        "LaCAM/LaCAM* whole-instance plan (PIBT generator), replayed tick by tick"
    }

    fn plugin(
        &self,
        spec: &PolicySpec,
        context: &PolicyContext,
    ) -> Result<Box<dyn Plugin>, PolicyRefusal> {
        let settings: LacamSettings = spec.settings_with_bare(&["Dcc"]).map_err(|e| {
            PolicyRefusal::bad_settings(
                "Lacam",
                &e,
                "`Lacam()`, `Lacam(guide: Dcc)` or e.g. `Lacam(refine: true, iterations: 200000, refine_iterations: 2000, lns_iterations: 300, lns_group: 8, time_limit: 2.0, swap: true, memory_limit_mb: 512, guide: Dcc(weights: \"fov9.safetensors\", ordering: Sorted, nodes: 1000))`",
            )
        })?;
        settings
            .check()
            .map_err(|(message, fix)| PolicyRefusal::new(message, fix))?;
        let guide = match &settings.guide {
            None => None,
            Some(g) => {
                let fov = context.fov;
                let path = match &g.weights {
                    Some(w) => context.resolve_path(w),
                    None => panofleet_dcc::default_weights_path(fov),
                };
                if g.weights.is_none() && !path.exists() {
                    return Err(PolicyRefusal::new(
                        format!(
                            "Lacam(guide: Dcc): no DCC weights are shipped for fov {fov} (looked for {})",
                            path.display()
                        ),
                        "set the scene's fov to one with shipped weights (3, 5, 7, 9, 11), or write `guide: Dcc(weights: \"path/to/weights.safetensors\")`",
                    ));
                }
                let network = panofleet_dcc::load_network(&path, fov).map_err(|e| {
                    PolicyRefusal::new(
                        format!("Lacam(guide: Dcc): {e}"),
                        "see docs/dcc.md for the weight format",
                    )
                })?;
                Some(network)
            }
        };
        Ok(Box::new(LacamPlugin { settings, guide }))
    }
}

/// Adds the planner and its replay.
///
/// | system | responsibility |
/// |---|---|
/// | `follow_lacam_plan` | plan on the first tick (and after a divergence), then one step of the plan per tick (Decide) |
pub struct LacamPlugin {
    /// Settings.
    pub settings: LacamSettings,
    /// The network of `guide: Dcc` (loaded by the factory), if any.
    pub guide: Option<Arc<DccNetwork>>,
}

/// What the planner did, for metrics and the bench harness.
#[derive(Resource, Clone, Debug, Default, PartialEq, Serialize)]
pub struct LacamReport {
    /// A search has run.
    pub planned: bool,
    /// The last search found a solution and the agents follow it.
    pub solved: bool,
    /// No solution within budget: the agents run PIBT per tick instead.
    pub fallback: bool,
    /// Why the last search stopped.
    pub stop: Option<StopReason>,
    /// Searches run again because the agents left the plan or goals changed.
    pub replans: u32,
    /// Of those, the searches run because some agent's goal changed.
    pub goal_replans: u32,
    /// High-level iterations of the last search.
    pub iterations: u64,
    /// Iterations until its first solution.
    pub first_iterations: u64,
    /// High-level nodes of the last search.
    pub nodes: u64,
    /// Σ of shortest-path distances from where the last search started.
    pub lower_bound: u64,
    /// Sum of costs of the first solution.
    pub first_sum_of_costs: u64,
    /// Network queries of the guide in all searches (`guide: Dcc`; 0 without one).
    pub guide_queries: u64,
    /// Request-reply pairs those queries chose (also added to the [`CommunicationLog`]).
    pub guide_pairs: u64,
    /// Agent rankings of guided nodes made by distance because the agent ran out of
    /// `patience` (0 without it).
    pub guide_impatient: u64,
    /// Sum of costs of the plan followed (the best found).
    pub sum_of_costs: u64,
    /// Sum of loss (LaCAM*'s objective) of the first solution.
    pub first_sum_of_loss: u64,
    /// Sum of loss of the plan followed.
    pub sum_of_loss: u64,
    /// Large-neighbourhood-search rounds run and kept.
    pub lns_iterations: u64,
    /// Rounds whose new paths were kept.
    pub lns_accepted: u64,
    /// Makespan of the plan followed, steps.
    pub makespan: u64,
    /// Wall-clock time to the first solution, milliseconds (not deterministic).
    pub first_solution_ms: f64,
    /// Wall-clock time of the last search, milliseconds (not deterministic).
    pub planning_ms: f64,
}

/// The plan being replayed and what is needed to plan again.
#[derive(Resource)]
pub struct LacamState {
    settings: LacamSettings,
    seed: u64,
    guide: Option<Arc<DccNetwork>>,
    boundary: Boundary,
    graph: Option<(u64, GridGraph)>,
    plan: Option<Plan>,
    cursor: usize,
    fallback: Option<PibtStepper>,
    here: Vec<u32>,
    goals: Vec<u32>,
    /// The goals the plan (or the failed search behind the fallback) was made for.
    planned_goals: Vec<Cell>,
}

impl LacamState {
    /// A state that plans on its first tick (unguided; see [`LacamState::with_guide`]).
    pub fn new(settings: LacamSettings, seed: u64) -> Self {
        Self {
            settings,
            seed,
            guide: None,
            boundary: Boundary::default(),
            graph: None,
            plan: None,
            cursor: 0,
            fallback: None,
            here: Vec::new(),
            goals: Vec::new(),
            planned_goals: Vec::new(),
        }
    }

    /// The same with `network` guiding the searches, its observations built with `boundary`
    /// outside the map (the scene's `observation_boundary`).
    pub fn with_guide(mut self, network: Arc<DccNetwork>, boundary: Boundary) -> Self {
        self.guide = Some(network);
        self.boundary = boundary;
        self
    }

    /// The plan being replayed (cell indices, row-major), if any.
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }
}

impl Plugin for LacamPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let seed = sim.scene().seed;
        let boundary = sim.scene().observation_boundary;
        let mut state = LacamState::new(self.settings.clone(), seed);
        if let Some(network) = &self.guide {
            state = state.with_guide(network.clone(), boundary);
        }
        sim.insert_resource(state);
        sim.insert_resource(LacamReport::default());
        sim.add_systems(SimSystems::Decide, follow_lacam_plan);
        Ok(())
    }

    fn name(&self) -> &str {
        "LacamPlugin"
    }
}

/// Plans when there is no plan for where the agents are, then writes the plan's next step
/// into [`Actions`] (or PIBT's, after a failed search).
pub fn follow_lacam_plan(
    index: Res<AgentIndex>,
    grid: Res<OccupancyGrid>,
    distances: Res<GoalDistances>,
    mut state: ResMut<LacamState>,
    mut report: ResMut<LacamReport>,
    mut actions: ResMut<Actions>,
    log: Option<ResMut<CommunicationLog>>,
) {
    let st = &mut *state;
    if st.fallback.is_some() && st.planned_goals != index.goals {
        // New goals: a search may succeed where the last one did not.
        st.fallback = None;
    }
    let pairs_before = report.guide_pairs;
    let planned =
        st.fallback.is_some() || plan_if_needed(st, &mut report, &index, &grid, &distances);
    if report.guide_pairs > pairs_before
        && let Some(mut log) = log
    {
        log.total_pairs += report.guide_pairs - pairs_before;
    }
    if !planned {
        st.fallback = Some(PibtStepper::new(index.len(), st.seed, st.settings.swap));
    }
    if let Some(fallback) = &mut st.fallback {
        fallback.step_world(&index, &grid, &distances, &mut actions);
        return;
    }
    let graph = &st.graph.as_ref().expect("built when planning").1;
    let plan = st.plan.as_ref().expect("planned above");
    if st.cursor + 1 < plan.len() {
        let next = plan.config(st.cursor + 1);
        for (i, a) in actions.0.iter_mut().enumerate() {
            *a = index.positions[i]
                .action_to(graph.cell(next[i]))
                .expect("plans move to neighbours");
        }
        st.cursor += 1;
    } else {
        actions.0.fill(Action::Stay);
    }
}

/// Makes sure there is a plan that starts where the agents are and ends on their current
/// goals (planning again when they left it, the grid changed or a goal changed); false when
/// the search found none.
fn plan_if_needed(
    st: &mut LacamState,
    report: &mut LacamReport,
    index: &AgentIndex,
    grid: &OccupancyGrid,
    distances: &GoalDistances,
) -> bool {
    if st.graph.as_ref().is_none_or(|(v, _)| *v != grid.version) {
        st.graph = Some((grid.version, GridGraph::new(&grid.map)));
        st.plan = None;
    }
    let graph = &st.graph.as_ref().expect("built above").1;
    st.here.clear();
    st.here
        .extend(index.positions.iter().map(|c| graph.index(*c)));
    st.goals.clear();
    st.goals.extend(index.goals.iter().map(|c| graph.index(*c)));
    let same_goals = st.planned_goals == index.goals;
    let on_plan = st
        .plan
        .as_ref()
        .is_some_and(|p| st.cursor < p.len() && p.config(st.cursor) == st.here.as_slice());
    if on_plan && same_goals {
        return true;
    }
    if report.planned {
        report.replans += 1;
        report.goal_replans += !same_goals as u32;
    }
    st.planned_goals.clone_from(&index.goals);
    let tables: Vec<&[u32]> = distances.tables.iter().map(|t| t.as_slice()).collect();
    let problem = PlanningProblem {
        graph,
        distances: &tables,
        goals: &st.goals,
    };
    let seed = st.seed ^ (report.replans as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let outcome = match (&st.guide, &st.settings.guide) {
        (Some(network), Some(g)) => {
            let mut guide = DccGuide::new(
                network,
                graph,
                &grid.map,
                grid.version,
                st.boundary,
                &st.goals,
                &distances.tables,
                g,
                seed,
            );
            let outcome = solve_guided(
                &problem,
                &st.here,
                &st.settings.search_config(),
                seed,
                Some(&mut guide),
            );
            let counts = guide.counts();
            report.guide_queries += counts.queries;
            report.guide_pairs += counts.pairs;
            report.guide_impatient += counts.impatient;
            outcome
        }
        _ => solve(&problem, &st.here, &st.settings.search_config(), seed),
    };
    record(report, &outcome, &problem, &st.here);
    st.cursor = 0;
    st.plan = outcome.best;
    st.plan.is_some()
}

fn record(
    report: &mut LacamReport,
    outcome: &SearchOutcome,
    problem: &PlanningProblem<'_>,
    starts: &[u32],
) {
    report.planned = true;
    report.solved = outcome.best.is_some();
    report.fallback = outcome.best.is_none();
    report.stop = outcome.stop;
    report.iterations = outcome.iterations;
    report.first_iterations = outcome.first_iterations;
    report.nodes = outcome.nodes;
    report.lower_bound = starts
        .iter()
        .enumerate()
        .map(|(i, &v)| problem.distances[i][v as usize] as u64)
        .sum();
    let goals = problem.goals;
    if let (Some(first), Some(best)) = (&outcome.first, &outcome.best) {
        report.first_sum_of_costs = first.sum_of_costs(goals);
        report.first_sum_of_loss = first.sum_of_loss(goals);
        report.sum_of_costs = best.sum_of_costs(goals);
        report.sum_of_loss = best.sum_of_loss(goals);
        report.makespan = best.makespan() as u64;
    }
    report.lns_iterations = outcome.lns.iterations;
    report.lns_accepted = outcome.lns.accepted;
    report.first_solution_ms = outcome.first_time.as_secs_f64() * 1e3;
    report.planning_ms = outcome.time.as_secs_f64() * 1e3;
}
