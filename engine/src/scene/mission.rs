//! The scene-file form of a fleet's mission (`mission: Explore(...)`): which exploration
//! planner assigns the robots' goals from the shared map, how often it replans, and where the
//! fleet's dock is; checked when the scene loads ([`validate_mission`]). The exploration plugin
//! (plugins/explore) runs it; see docs/fleet.md.

use serde::Deserialize;

use super::{Scene, SceneError};
use crate::resources::EpisodeEnd;

/// What a fleet does beyond reaching its scene goals.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(from = "MissionFields")]
pub enum MissionSpec {
    /// Explore the building: goals come from the shared map, never from the ground truth.
    Explore(ExploreSpec),
}

/// The scene-file form of [`MissionSpec`]: a struct variant, written `Explore(planner: …)`
/// like the scene's other variants, each field optional.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
enum MissionFields {
    Explore {
        #[serde(default)]
        planner: Option<ExplorePlanner>,
        #[serde(default)]
        update_every: Option<u32>,
        #[serde(default)]
        coverage_every: Option<u32>,
        #[serde(default)]
        dock: Option<(i32, i32)>,
        #[serde(default)]
        min_frontier: Option<u32>,
        #[serde(default)]
        viewpoint_stride: Option<u32>,
        #[serde(default)]
        sweep_spacing: Option<u32>,
    },
}

impl From<MissionFields> for MissionSpec {
    fn from(f: MissionFields) -> Self {
        let MissionFields::Explore {
            planner,
            update_every,
            coverage_every,
            dock,
            min_frontier,
            viewpoint_stride,
            sweep_spacing,
        } = f;
        let d = ExploreSpec::default();
        MissionSpec::Explore(ExploreSpec {
            planner: planner.unwrap_or(d.planner),
            update_every: update_every.unwrap_or(d.update_every),
            coverage_every: coverage_every.unwrap_or(d.coverage_every),
            dock: dock.or(d.dock),
            min_frontier: min_frontier.unwrap_or(d.min_frontier),
            viewpoint_stride: viewpoint_stride.unwrap_or(d.viewpoint_stride),
            sweep_spacing: sweep_spacing.unwrap_or(d.sweep_spacing),
        })
    }
}

/// An exploration mission.
#[derive(Clone, Debug, PartialEq)]
pub struct ExploreSpec {
    /// Who picks the next goals.
    pub planner: ExplorePlanner,
    /// Ticks between updates of the explored grid projected from the map (and replanning).
    pub update_every: u32,
    /// Ticks between measurements of the surface coverage (evaluation only; it never steers).
    pub coverage_every: u32,
    /// The cell the fleet starts from: `panofleet explore --robots N` puts the N robots on the
    /// free cells nearest to it (default: the first agent's start).
    pub dock: Option<(i32, i32)>,
    /// Frontier clusters smaller than this many cells are ignored.
    pub min_frontier: u32,
    /// Viewpoint candidates lie on every `viewpoint_stride`-th cell (Viewpoints planner).
    pub viewpoint_stride: u32,
    /// Rows of a sweep are this many cells apart (Sweep planner).
    pub sweep_spacing: u32,
}

impl Default for ExploreSpec {
    fn default() -> Self {
        Self {
            planner: ExplorePlanner::Frontier,
            update_every: 4,
            coverage_every: 10,
            dock: None,
            min_frontier: 2,
            viewpoint_stride: 3,
            sweep_spacing: 4,
        }
    }
}

/// An exploration planner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Deserialize)]
pub enum ExplorePlanner {
    /// Frontier-based exploration (Yamauchi 1997): frontier cells between observed-free and
    /// unknown space in the occupancy projected from the map, clustered, assigned by path cost
    /// with a rule that keeps robots apart.
    #[default]
    Frontier,
    /// Coverage viewpoints: candidate cells scored by the unknown cells their 360° camera
    /// would see (rays cast over the grid projected from the map), assigned greedily by gain
    /// over path cost.
    Viewpoints,
    /// A precomputed boustrophedon sweep of the floor plan split among the robots (needs no
    /// map: the baseline).
    Sweep,
}

impl ExplorePlanner {
    /// The name used in scenes and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ExplorePlanner::Frontier => "Frontier",
            ExplorePlanner::Viewpoints => "Viewpoints",
            ExplorePlanner::Sweep => "Sweep",
        }
    }
}

/// Checks the scene's `mission` and its episode end: intervals, the dock, and that an
/// exploration maps (it needs `mapping` and cameras) and a coverage end has a mission.
pub fn validate_mission(scene: &Scene) -> Result<(), SceneError> {
    if let EpisodeEnd::Coverage(c) = scene.end {
        if !(c > 0.0 && c <= 1.0) {
            return Err(scene.error(
                "end",
                format!("a coverage target is a share of the surface in (0, 1], found {c}"),
                "use e.g. end: Coverage(0.95)",
            ));
        }
        if scene.mission.is_none() {
            return Err(scene.error(
                "end",
                "a coverage target needs a mission that measures coverage",
                "add `mission: Explore()` (and `mapping: ()`), or use end: TickBudget",
            ));
        }
    }
    let Some(MissionSpec::Explore(e)) = &scene.mission else {
        return Ok(());
    };
    for (field, v) in [
        ("update_every", e.update_every),
        ("coverage_every", e.coverage_every),
        ("viewpoint_stride", e.viewpoint_stride),
        ("sweep_spacing", e.sweep_spacing),
    ] {
        if v == 0 || v > 100_000 {
            return Err(scene.error(
                &format!("mission.{field}"),
                format!("{field} must be between 1 and 100000, found {v}"),
                "use e.g. 4",
            ));
        }
    }
    if e.planner != ExplorePlanner::Sweep && scene.mapping.is_none() {
        return Err(scene.error(
            "mission",
            format!(
                "the {} planner reads the fleet's map, but the scene does not map",
                e.planner.name()
            ),
            "add `mapping: ()` and cameras on the robots, or use planner: Sweep",
        ));
    }
    if scene.mapping.is_none() && matches!(scene.end, EpisodeEnd::Coverage(_)) {
        return Err(scene.error(
            "mapping",
            "a coverage target is measured on the fleet's map, but the scene does not map",
            "add `mapping: ()` and cameras on the robots",
        ));
    }
    Ok(())
}
