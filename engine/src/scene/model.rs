//! The scene file model (RON via serde): map source, agents, field of view, policy and its
//! settings, rewards, episode length, seed, robot body and motion, world geometry, obstacles.

use std::path::PathBuf;

use serde::{Deserialize, Deserializer};

use crate::components::Material;
use crate::fov::Fov;
use crate::grid::{Cell, GridMap};
use crate::resources::{Boundary, EpisodeEnd, GoalSource, RewardTable, RobotModel};

/// A scenario: everything needed to build a world and run an episode.
#[derive(Clone, Debug, Deserialize)]
#[serde(rename = "Scene", deny_unknown_fields)]
pub struct Scene {
    /// Display name.
    #[serde(default)]
    pub name: String,
    /// Root of every random stream.
    #[serde(default)]
    pub seed: u64,
    /// Where the map comes from.
    pub map: MapSpec,
    /// Where the agents come from (not needed when the map source carries agents).
    #[serde(default)]
    pub agents: Option<AgentsSpec>,
    /// Observation window side l, odd and smaller than the map.
    #[serde(default)]
    pub fov: Fov,
    /// What the observation window shows outside the map.
    #[serde(default)]
    pub observation_boundary: Boundary,
    /// The policy and its settings, e.g. `Greedy()` or `Dcc(weights: "…", fov: 9)`.
    pub policy: PolicySpec,
    /// Reward table.
    #[serde(default)]
    pub rewards: RewardTable,
    /// Episode length limit, ticks.
    #[serde(default = "defaults::max_steps")]
    pub max_steps: u32,
    /// What else ends the episode: `AllOnGoals` (default), `TickBudget` (lifelong goals run
    /// their whole budget) or `Coverage(0.95)` (an exploration mission's coverage target).
    #[serde(default)]
    pub end: EpisodeEnd,
    /// Where goals come from as the episode runs: `Fixed` (the default) or `Lifelong` (a new
    /// goal on every arrival; needs `end: TickBudget`).
    #[serde(default)]
    pub goals: GoalSource,
    /// What the fleet is for beyond its scene goals, e.g. `Explore(planner: Frontier)`
    /// (docs/fleet.md).
    #[serde(default)]
    pub mission: Option<super::PluginSection>,
    /// Robot body and motion.
    #[serde(default)]
    pub robot: RobotSpec,
    /// Side of a grid cell, metres.
    #[serde(default = "defaults::cell_size")]
    pub cell_size: f32,
    /// Length of one tick, seconds.
    #[serde(default = "defaults::tick_seconds")]
    pub tick_seconds: f64,
    /// Height of the ceiling, metres.
    #[serde(default = "defaults::room_height")]
    pub room_height: f32,
    /// Height and material of the map's blocked cells.
    #[serde(default)]
    pub walls: WallSpec,
    /// Obstacles in metres beyond the map's blocked cells.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// Continuous collision checking of robot bodies.
    #[serde(default)]
    pub physics: PhysicsSpec,
    /// IMUs mounted on agents (presets with overrides; the IMU plugin's section, see
    /// docs/imu.md).
    #[serde(default)]
    pub imus: Option<super::PluginSection>,
    /// 360° and perspective cameras, mounted on agents or on stands (the capture plugin's
    /// section, see docs/capture.md).
    #[serde(default)]
    pub cameras: Option<super::PluginSection>,
    /// Fuse what the cameras capture into a TSDF map in the Map stage; see docs/mapping.md.
    #[serde(default)]
    pub mapping: Option<super::PluginSection>,
    /// Where the scene came from (set by the loader).
    #[serde(skip)]
    pub source: SceneSource,
}

/// The file and text a scene was read from, for error positions and relative paths.
#[derive(Clone, Debug, Default)]
pub struct SceneSource {
    /// The scene file (`None` for scenes built in code).
    pub path: Option<PathBuf>,
    /// The RON text.
    pub text: String,
}

mod defaults {
    pub fn max_steps() -> u32 {
        256
    }
    pub fn cell_size() -> f32 {
        1.0
    }
    pub fn tick_seconds() -> f64 {
        1.0
    }
    pub fn room_height() -> f32 {
        2.5
    }
}

/// A map source.
#[derive(Clone, Debug, Deserialize)]
pub enum MapSpec {
    /// Rows written in the scene: `.` free, `@` blocked (also `T`, `O`, `W`, `#`).
    Ascii(Vec<String>),
    /// A MovingAI `.map` file or a file of bare ASCII rows (path relative to the scene file;
    /// `${VAR}` and `${VAR:-default}` expand from the environment).
    File(String),
    /// A DCC-style random map.
    Random {
        /// Rows.
        height: u32,
        /// Columns.
        width: u32,
        /// Probability that a cell is blocked.
        density: f64,
    },
    /// One instance of the DCC test set: map and agents.
    TestSet {
        /// The test-set folder (holding `40x40-16a/` etc.).
        dir: String,
        /// Map side.
        size: u32,
        /// Agent count.
        agents: usize,
        /// Instance number.
        instance: u32,
    },
    /// A map built in code (bench suites, tests).
    #[serde(skip)]
    Grid(GridMap),
}

/// An agent source.
#[derive(Clone, Debug, Deserialize)]
pub enum AgentsSpec {
    /// Starts and goals listed in the scene.
    Explicit(Vec<AgentSpec>),
    /// `n` agents placed as the DCC generator does (start and goal in one component, all
    /// cells distinct), from the scene seed.
    Random(usize),
    /// The first `count` lines of a MovingAI `.scen` file.
    Scen {
        /// The `.scen` file (relative to the scene file).
        file: String,
        /// How many agents.
        count: usize,
    },
}

/// One agent's start and goal, (row, col).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// Start cell (row, col).
    pub start: (i32, i32),
    /// Goal cell (row, col).
    pub goal: (i32, i32),
}

impl AgentSpec {
    /// Start as a cell.
    pub fn start_cell(&self) -> Cell {
        Cell::new(self.start.0, self.start.1)
    }
    /// Goal as a cell.
    pub fn goal_cell(&self) -> Cell {
        Cell::new(self.goal.0, self.goal.1)
    }
}

/// Robot body and motion model.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSpec {
    /// Disc radius, metres.
    pub radius: f32,
    /// Body height, metres.
    pub height: f32,
    /// Holonomic or differential drive.
    pub model: RobotModel,
    /// Peak linear speed, metres per second.
    pub max_speed: f32,
    /// Peak yaw rate, radians per second.
    pub max_yaw_rate: f32,
}

impl Default for RobotSpec {
    fn default() -> Self {
        Self {
            radius: 0.3,
            height: 0.5,
            model: RobotModel::Holonomic,
            max_speed: 2.0,
            max_yaw_rate: std::f32::consts::TAU,
        }
    }
}

/// Height and material of the map's blocked cells.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WallSpec {
    /// Height, metres (defaults to the room height).
    pub height: Option<f32>,
    /// Material.
    pub material: Material,
}

impl Default for WallSpec {
    fn default() -> Self {
        Self {
            height: None,
            material: Material::Wall,
        }
    }
}

/// An obstacle in metres (world frame: x = column direction, y = up the map).
#[derive(Clone, Debug, Deserialize)]
pub enum ObstacleSpec {
    /// An axis-aligned box.
    Box {
        /// Minimum corner (x, y), metres.
        min: (f32, f32),
        /// Maximum corner (x, y), metres.
        max: (f32, f32),
        /// Height, metres.
        height: f32,
        /// Material.
        #[serde(default)]
        material: Material,
    },
    /// A vertical cylinder.
    Circle {
        /// Centre (x, y), metres.
        center: (f32, f32),
        /// Radius, metres.
        radius: f32,
        /// Height, metres.
        height: f32,
        /// Material.
        #[serde(default)]
        material: Material,
    },
}

impl ObstacleSpec {
    /// The obstacle entity's component.
    pub fn obstacle(&self) -> crate::components::Obstacle {
        use crate::components::{Obstacle, ObstacleShape};
        match self {
            ObstacleSpec::Box {
                min,
                max,
                height,
                material,
            } => Obstacle {
                shape: ObstacleShape::Box {
                    min: glam::Vec2::new(min.0, min.1),
                    max: glam::Vec2::new(max.0, max.1),
                },
                height: *height,
                material: material.clone(),
            },
            ObstacleSpec::Circle {
                center,
                radius,
                height,
                material,
            } => Obstacle {
                shape: ObstacleShape::Circle {
                    center: glam::Vec2::new(center.0, center.1),
                    radius: *radius,
                },
                height: *height,
                material: material.clone(),
            },
        }
    }
}

/// Continuous collision checking.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsSpec {
    /// Whether robot bodies are checked for contacts while moving.
    pub enabled: bool,
    /// Sub-steps per tick.
    pub substeps: u32,
}

impl Default for PhysicsSpec {
    fn default() -> Self {
        Self {
            enabled: true,
            substeps: 8,
        }
    }
}

/// A policy as written in the scene: its variant name and the RON text of its settings,
/// deserialised by the policy plugin that registers that name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PolicySpec {
    /// Variant name, e.g. `Greedy`, `Dcc`.
    pub name: String,
    /// The full RON value, e.g. `Dcc(weights: "w.safetensors", fov: 9)`.
    pub ron: String,
}

impl PolicySpec {
    /// Parses a RON policy value such as `Pibt()` or `Dcc(fov: 9)`.
    pub fn parse(ron: &str) -> Result<Self, String> {
        let trimmed = ron.trim();
        let name: String = trimmed
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() || !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
            return Err(format!(
                "expected a policy such as `Greedy()` or `Dcc(weights: \"…\", fov: 9)`, found {trimmed:?}"
            ));
        }
        Ok(Self {
            name,
            ron: trimmed.to_string(),
        })
    }

    /// Deserialises the settings into the policy's own type (a struct named like the variant).
    pub fn settings<'a, T: Deserialize<'a>>(&'a self) -> Result<T, ron::error::SpannedError> {
        ron::from_str(&self.ron)
    }

    /// [`settings`](Self::settings) where the nested values named in `bare` may be written
    /// without brackets: `Dcc(shield: Pibt)` reads as `Dcc(shield: Pibt())` (a RON struct
    /// needs its brackets). Names inside string literals are left alone.
    pub fn settings_with_bare<T: serde::de::DeserializeOwned>(
        &self,
        bare: &[&str],
    ) -> Result<T, ron::error::SpannedError> {
        ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
            .from_str(&bracket_bare_names(&self.ron, bare))
    }
}

/// `text` with `()` after every identifier of `names` that is not followed by `(`, outside
/// string literals.
pub fn bracket_bare_names(text: &str, names: &[&str]) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len() + 8);
    let mut i = 0;
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    while i < chars.len() {
        let c = chars[i];
        if c == '"' {
            // Copy the string literal, escapes included.
            out.push(c);
            i += 1;
            while i < chars.len() {
                out.push(chars[i]);
                if chars[i] == '\\' && i + 1 < chars.len() {
                    out.push(chars[i + 1]);
                    i += 2;
                    continue;
                }
                i += 1;
                if chars[i - 1] == '"' {
                    break;
                }
            }
            continue;
        }
        if ident(c) && (i == 0 || !ident(chars[i - 1])) {
            let start = i;
            while i < chars.len() && ident(chars[i]) {
                i += 1;
            }
            let word: String = chars[start..i].iter().collect();
            out.push_str(&word);
            let next = chars[i..].iter().find(|c| !c.is_whitespace());
            // The outermost value (the policy itself) keeps its own form.
            if start > 0 && names.contains(&word.as_str()) && next != Some(&'(') {
                out.push_str("()");
            }
            continue;
        }
        out.push(c);
        i += 1;
    }
    out
}

impl<'de> Deserialize<'de> for PolicySpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw: Box<ron::value::RawValue> = Deserialize::deserialize(d)?;
        PolicySpec::parse(raw.get_ron()).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::bracket_bare_names;

    #[test]
    fn bare_nested_names_get_brackets_outside_strings_only() {
        let names = ["Pibt", "Dcc"];
        assert_eq!(
            bracket_bare_names("Dcc(shield: Pibt)", &names),
            "Dcc(shield: Pibt())"
        );
        assert_eq!(
            bracket_bare_names("Lacam(guide: Dcc, swap: true)", &names),
            "Lacam(guide: Dcc(), swap: true)"
        );
        assert_eq!(
            bracket_bare_names("Dcc(shield: Pibt (swap: true))", &names),
            "Dcc(shield: Pibt (swap: true))"
        );
        assert_eq!(
            bracket_bare_names(r#"Dcc(weights: "Pibt \"Dcc\".st", shield: PibtX)"#, &names),
            r#"Dcc(weights: "Pibt \"Dcc\".st", shield: PibtX)"#
        );
    }
}
