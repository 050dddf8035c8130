//! Reading scene files, resolving their map and agents into an [`Instance`], and validating
//! every field that parsing alone cannot check.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::error::{SceneError, display_file, message_and_fix};
use super::locate::{locate, parse_path};
use super::model::{AgentsSpec, MapSpec, ObstacleSpec, PolicySpec, Scene, SceneSource};
use crate::fov::Fov;
use crate::grid::GridMap;
use crate::map::{self, AgentPlacement, MapError, Origin, TestSetInstance};
use crate::resources::{Boundary, RewardTable};
use crate::rng::stream;

/// A resolved scenario: the map and every agent's start and goal.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Instance {
    /// The grid.
    pub map: GridMap,
    /// Starts and goals.
    pub agents: AgentPlacement,
}

/// Overrides for `${VAR}` expansion in scene paths; variables not listed come from the
/// environment.
#[derive(Clone, Debug, Default)]
pub struct PathVars(pub HashMap<String, String>);

impl PathVars {
    fn get(&self, name: &str) -> Option<String> {
        self.0
            .get(name)
            .cloned()
            .or_else(|| std::env::var(name).ok())
    }
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        Self::load_with(path, &PathVars::default())
    }

    /// Reads a scene file, expanding `${VAR}` in its paths from `vars` then the environment.
    pub fn load_with(path: &Path, vars: &PathVars) -> Result<Scene, SceneError> {
        let text = crate::io::read_input_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_ron_with(&text, Some(path.to_path_buf()), vars)
    }

    /// Parses scene text; `path` (if any) is used for errors and relative paths.
    pub fn from_ron(text: &str, path: Option<PathBuf>) -> Result<Scene, SceneError> {
        Self::from_ron_with(text, path, &PathVars::default())
    }

    /// Parses scene text with explicit path variables.
    pub fn from_ron_with(
        text: &str,
        path: Option<PathBuf>,
        vars: &PathVars,
    ) -> Result<Scene, SceneError> {
        let options = ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
        let mut scene: Scene = options.from_str(text).map_err(|e| {
            let (message, fix) = message_and_fix(&e.code);
            SceneError::Syntax {
                file: display_file(path.as_deref()),
                line: e.span.start.line,
                col: e.span.start.col,
                message,
                fix,
            }
        })?;
        scene.source = SceneSource {
            path,
            text: text.to_string(),
        };
        scene.expand_paths(vars)?;
        scene.validate_settings()?;
        Ok(scene)
    }

    /// A scene built in code from a resolved instance, with default settings.
    pub fn from_instance(name: impl Into<String>, instance: Instance, policy: PolicySpec) -> Scene {
        Scene {
            name: name.into(),
            seed: 0,
            map: MapSpec::Grid(instance.map),
            agents: Some(AgentsSpec::Explicit(
                instance
                    .agents
                    .starts
                    .iter()
                    .zip(&instance.agents.goals)
                    .map(|(s, g)| super::model::AgentSpec {
                        start: (s.row, s.col),
                        goal: (g.row, g.col),
                    })
                    .collect(),
            )),
            fov: Fov::DEFAULT,
            observation_boundary: Boundary::Obstacle,
            policy,
            rewards: RewardTable::default(),
            max_steps: 256,
            end: Default::default(),
            goals: Default::default(),
            mission: None,
            robot: Default::default(),
            cell_size: 1.0,
            tick_seconds: 1.0,
            room_height: 2.5,
            walls: Default::default(),
            obstacles: Vec::new(),
            physics: Default::default(),
            imus: None,
            cameras: None,
            mapping: None,
            source: SceneSource::default(),
        }
    }

    /// An error located at `field` (a path such as `agents[3].start`).
    pub fn error(
        &self,
        field: &str,
        message: impl Into<String>,
        fix: impl Into<String>,
    ) -> SceneError {
        let (line, col) = if self.source.text.is_empty() {
            (0, 0)
        } else {
            locate(&self.source.text, &parse_path(field))
        };
        SceneError::Invalid {
            file: display_file(self.source.path.as_deref()),
            line,
            col,
            field: field.to_string(),
            message: message.into(),
            fix: fix.into(),
        }
    }

    /// The folder relative paths in the scene are resolved from.
    pub fn base_dir(&self) -> PathBuf {
        self.source
            .path
            .as_deref()
            .and_then(Path::parent)
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }

    /// A path from the scene, resolved relative to the scene file's folder.
    pub fn resolve_path(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir().join(p)
        }
    }

    fn expand_paths(&mut self, vars: &PathVars) -> Result<(), SceneError> {
        let expand = |scene: &Scene, field: &str, value: &str| -> Result<String, SceneError> {
            expand_vars(value, vars).map_err(|var| {
                scene.error(
                    field,
                    format!("the path uses ${{{var}}} but {var} is not set"),
                    format!("set {var} in the environment, or write `${{{var}:-default}}`"),
                )
            })
        };
        let mut map = self.map.clone();
        match &mut map {
            MapSpec::File(f) => *f = expand(self, "map", f)?,
            MapSpec::TestSet { dir, .. } => *dir = expand(self, "map.dir", dir)?,
            _ => {}
        }
        self.map = map;
        let mut agents = self.agents.clone();
        if let Some(AgentsSpec::Scen { file, .. }) = &mut agents {
            *file = expand(self, "agents.file", file)?;
        }
        self.agents = agents;
        Ok(())
    }

    /// Resolves the map and agents and validates them: map and fleet within the limits
    /// (engine/src/limits.rs), starts and goals inside the map, on free cells (free of the
    /// obstacles in metres too), distinct, each goal reachable from its start around every
    /// obstacle; FOV smaller than the map. Random agents are placed on the cells the
    /// obstacles leave free.
    pub fn instance(&self) -> Result<Instance, SceneError> {
        if let MapSpec::Random { height, width, .. } = &self.map {
            crate::limits::check_map_size(*height, *width)
                .map_err(|(m, fix)| self.error("map", m, fix))?;
        }
        let (map, provided) = self.resolve_map()?;
        crate::limits::check_map_size(map.height(), map.width())
            .map_err(|(m, fix)| self.error("map", m, fix))?;
        self.fov
            .fits(map.height(), map.width())
            .map_err(|e| self.error("fov", e.to_string(), e.fix()))?;
        // Agents are placed and checked on the grid the obstacles in metres leave free, as
        // the world's occupancy grid will be once they are rasterised.
        let occupied = self.occupancy(&map)?;
        let agents = match (&self.agents, provided) {
            (Some(_), Some(_)) => {
                return Err(self.error("agents", "the test-set map already provides the agents", "remove the `agents` field"));
            }
            (None, Some(p)) => p,
            (None, None) => return Err(self.error("agents", "the scene has no agents", "add `agents: Explicit([...])`, `agents: Random(16)` or `agents: Scen(file: \"…\", count: N)`")),
            (Some(spec), None) => {
                // The fleet's size is checked before any agent is placed.
                let n = match spec {
                    AgentsSpec::Explicit(list) => list.len(),
                    AgentsSpec::Random(n) => *n,
                    AgentsSpec::Scen { count, .. } => *count,
                };
                crate::limits::check_agents(n, map.len() as u64)
                    .map_err(|(m, fix)| self.error("agents", m, fix))?;
                self.resolve_agents(spec, &occupied)?
            }
        };
        crate::limits::check_agents(agents.starts.len(), map.len() as u64)
            .map_err(|(m, fix)| self.error("agents", m, fix))?;
        self.validate_agents(&occupied, &agents)?;
        Ok(Instance { map, agents })
    }

    /// `map` with the cells the scene's obstacles in metres block; each obstacle must lie
    /// within [`crate::limits::OBSTACLE_MARGIN_M`] of the map.
    pub fn occupancy(&self, map: &GridMap) -> Result<GridMap, SceneError> {
        if self.obstacles.is_empty() {
            return Ok(map.clone());
        }
        let world = self.world_config(map);
        let margin = crate::limits::OBSTACLE_MARGIN_M;
        let (w, h) = (
            map.width() as f64 * self.cell_size as f64,
            map.height() as f64 * self.cell_size as f64,
        );
        let mut occupied = map.clone();
        for (i, o) in self.obstacles.iter().enumerate() {
            let (lo, hi) = match o {
                ObstacleSpec::Box { min, max, .. } => (*min, *max),
                ObstacleSpec::Circle { center, radius, .. } => (
                    (center.0 - radius, center.1 - radius),
                    (center.0 + radius, center.1 + radius),
                ),
            };
            let inside = lo.0 as f64 >= -margin
                && lo.1 as f64 >= -margin
                && hi.0 as f64 <= w + margin
                && hi.1 as f64 <= h + margin;
            if !inside {
                return Err(self.error(
                    &format!("obstacles[{i}]"),
                    format!(
                        "the obstacle spans x {}..{} m, y {}..{} m, more than {margin} m beyond the map (x 0..{w} m, y 0..{h} m)",
                        lo.0, hi.0, lo.1, hi.1
                    ),
                    "place obstacles on the map (metres, x along the columns, y up the map from the bottom edge)",
                ));
            }
            crate::sync::rasterize_obstacle(&mut occupied, &world, &o.obstacle());
        }
        Ok(occupied)
    }

    fn world_config(&self, map: &GridMap) -> crate::resources::WorldConfig {
        crate::resources::WorldConfig {
            cell_size: self.cell_size,
            rows: map.height(),
            room_height: self.room_height,
        }
    }

    /// The first obstacle in metres that blocks `cell`, if any.
    fn obstacle_on(&self, map: &GridMap, cell: crate::grid::Cell) -> Option<usize> {
        let world = self.world_config(map);
        self.obstacles.iter().position(|o| {
            let mut one = GridMap::new(map.height(), map.width());
            crate::sync::rasterize_obstacle(&mut one, &world, &o.obstacle());
            one.is_blocked(cell)
        })
    }

    fn resolve_map(&self) -> Result<(GridMap, Option<AgentPlacement>), SceneError> {
        match &self.map {
            MapSpec::Ascii(rows) => {
                let origin = Origin::Inline(self.source.path.clone().unwrap_or_default());
                map::parse_ascii_rows(rows, &origin, 1, 1)
                    .map(|m| (m, None))
                    .map_err(|e| match e {
                        // Positions come back relative to the rows; move them into the scene text.
                        MapError::Syntax {
                            origin,
                            line,
                            col,
                            message,
                            fix,
                        } if !self.source.text.is_empty() => {
                            let row = format!("map[{}]", line - 1);
                            let (l, c) = locate(&self.source.text, &parse_path(&row));
                            MapError::Syntax {
                                origin,
                                line: l,
                                col: c + col,
                                message,
                                fix,
                            }
                            .into()
                        }
                        e => e.into(),
                    })
            }
            MapSpec::File(f) => {
                let path = self.resolve_path(f);
                match map::read_map(&path) {
                    Ok(m) => Ok((m, None)),
                    Err(MapError::Io { source, .. }) => Err(self.error(
                        "map",
                        format!("cannot read the map file {}: {source}", path.display()),
                        "check the path (relative paths start at the scene file's folder)",
                    )),
                    Err(e) => Err(e.into()),
                }
            }
            MapSpec::Random {
                height,
                width,
                density,
            } => {
                if *height < 2 || *width < 2 {
                    return Err(self.error(
                        "map",
                        "a random map needs at least 2 rows and 2 columns",
                        "use e.g. height: 40, width: 40",
                    ));
                }
                if !(0.0..1.0).contains(density) {
                    return Err(self.error(
                        "map.density",
                        format!("density must be in [0, 1), found {density}"),
                        "use e.g. 0.3",
                    ));
                }
                let map = map::generate_map(
                    *height,
                    *width,
                    *density,
                    &mut stream(self.seed, "scene.map", 0),
                )
                .map_err(|e| match e {
                    MapError::TooLarge { message, fix } => self.error("map", message, fix),
                    e => e.into(),
                })?;
                Ok((map, None))
            }
            MapSpec::TestSet {
                dir,
                size,
                agents,
                instance,
            } => {
                let dir = self.resolve_path(dir);
                match TestSetInstance::load(&dir, *size, *agents, *instance) {
                    Ok(t) => Ok((t.map, Some(t.agents))),
                    Err(MapError::Io { path, source }) => Err(self.error(
                        "map",
                        format!("cannot read the test-set file {}: {source}", path.display()),
                        "check `dir` (the folder holding 40x40-16a/ and the like), `size`, `agents` and `instance`",
                    )),
                    Err(e) => Err(e.into()),
                }
            }
            MapSpec::Grid(m) => Ok((m.clone(), None)),
        }
    }

    fn resolve_agents(
        &self,
        spec: &AgentsSpec,
        map: &GridMap,
    ) -> Result<AgentPlacement, SceneError> {
        match spec {
            AgentsSpec::Explicit(list) => {
                if list.is_empty() {
                    return Err(self.error(
                        "agents",
                        "the agent list is empty",
                        "list at least one agent: `(start: (r, c), goal: (r, c))`",
                    ));
                }
                Ok(AgentPlacement {
                    starts: list.iter().map(|a| a.start_cell()).collect(),
                    goals: list.iter().map(|a| a.goal_cell()).collect(),
                })
            }
            AgentsSpec::Random(n) => {
                if *n == 0 {
                    return Err(self.error(
                        "agents",
                        "Random(0) places no agents",
                        "use a positive count",
                    ));
                }
                map::place_agents(map, *n, &mut stream(self.seed, "scene.agents", 0)).ok_or_else(|| {
                    self.error("agents", format!("the map's connected free areas cannot hold {n} distinct start/goal pairs"), "use fewer agents or a map with fewer obstacles")
                })
            }
            AgentsSpec::Scen { file, count } => {
                if *count == 0 {
                    return Err(self.error(
                        "agents.count",
                        "count: 0 takes no agent from the scenario, and a fleet of none is solved before it starts",
                        "use a positive count, e.g. count: 16",
                    ));
                }
                let path = self.resolve_path(file);
                let entries = match map::read_scen(&path) {
                    Ok(e) => e,
                    Err(MapError::Io { source, .. }) => {
                        return Err(self.error(
                            "agents.file",
                            format!("cannot read the scenario file {}: {source}", path.display()),
                            "check the path (relative paths start at the scene file's folder)",
                        ));
                    }
                    Err(e) => return Err(e.into()),
                };
                if entries.len() < *count {
                    return Err(self.error(
                        "agents.count",
                        format!(
                            "{} lists {} agents, fewer than count = {count}",
                            path.display(),
                            entries.len()
                        ),
                        "lower count or use a larger .scen file",
                    ));
                }
                let origin = Origin::File(path.clone());
                // The map a line names: a .scen written for another map of the same size
                // would give starts and goals that mean nothing on this one.
                let map_name = match &self.map {
                    MapSpec::File(f) => Path::new(f)
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned()),
                    _ => None,
                };
                for e in &entries[..*count] {
                    let named = Path::new(&e.map)
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned());
                    if let (Some(ours), Some(named)) = (&map_name, named)
                        && !e.map.is_empty()
                        && *ours != named
                    {
                        return Err(MapError::Syntax {
                            origin: origin.clone(),
                            line: e.line,
                            col: 1,
                            message: format!(
                                "the line is for the map {named} but the scene's map is {ours}"
                            ),
                            fix: "use the .scen file that belongs to the map (or the map it names)"
                                .into(),
                        }
                        .into());
                    }
                    if e.width != map.width() || e.height != map.height() {
                        return Err(MapError::Syntax {
                            origin: origin.clone(),
                            line: e.line,
                            col: 1,
                            message: format!(
                                "the line is for a {}x{} map but the scene's map is {}x{}",
                                e.width,
                                e.height,
                                map.width(),
                                map.height()
                            ),
                            fix: "use the .scen file that belongs to the map".into(),
                        }
                        .into());
                    }
                }
                let entries = &entries[..*count];
                Ok(AgentPlacement {
                    starts: entries.iter().map(|e| e.start).collect(),
                    goals: entries.iter().map(|e| e.goal).collect(),
                })
            }
        }
    }

    fn agent_field(&self, i: usize, what: &str) -> String {
        match &self.agents {
            Some(AgentsSpec::Explicit(_)) => format!("agents[{i}].{what}"),
            Some(AgentsSpec::Scen { .. }) => "agents.file".to_string(),
            _ => "agents".to_string(),
        }
    }

    fn validate_agents(&self, map: &GridMap, agents: &AgentPlacement) -> Result<(), SceneError> {
        let mut start_of = HashMap::new();
        let mut goal_of = HashMap::new();
        let where_ = |i: usize| match &self.agents {
            Some(AgentsSpec::Scen { .. }) => format!(" (agent {i}, .scen line {})", i + 2),
            _ => format!(" (agent {i})"),
        };
        for (i, (s, g)) in agents.starts.iter().zip(&agents.goals).enumerate() {
            for (cell, what) in [(s, "start"), (g, "goal")] {
                if !map.contains(*cell) {
                    return Err(self.error(
                        &self.agent_field(i, what),
                        format!(
                            "{what} {cell}{} is outside the {}x{} map",
                            where_(i),
                            map.height(),
                            map.width()
                        ),
                        "cells are (row, col) with 0 ≤ row < height and 0 ≤ col < width",
                    ));
                }
                if map.is_blocked(*cell) {
                    return Err(match self.obstacle_on(map, *cell) {
                        Some(k) => self.error(
                            &self.agent_field(i, what),
                            format!(
                                "{what} {cell}{} is under obstacles[{k}] (the obstacles in metres block every cell they overlap)",
                                where_(i)
                            ),
                            format!("move the {what} to a free cell, or move or shrink obstacles[{k}]"),
                        ),
                        None => self.error(
                            &self.agent_field(i, what),
                            format!("{what} {cell}{} is on an obstacle", where_(i)),
                            "move it to a free cell ('.')",
                        ),
                    });
                }
            }
            if let Some(j) = start_of.insert(*s, i) {
                return Err(self.error(
                    &self.agent_field(i, "start"),
                    format!("agents {j} and {i} both start on {s}"),
                    "give every agent its own start cell",
                ));
            }
            if let Some(j) = goal_of.insert(*g, i) {
                return Err(self.error(
                    &self.agent_field(i, "goal"),
                    format!("agents {j} and {i} share the goal {g}"),
                    "give every agent its own goal cell",
                ));
            }
        }
        // A goal is reachable exactly when it lies in the start's 4-connected component.
        let (component, _) = map.components();
        for (i, (s, g)) in agents.starts.iter().zip(&agents.goals).enumerate() {
            if component[map.index(*s)] != component[map.index(*g)] {
                let around = if self.obstacles.is_empty() {
                    ""
                } else {
                    " (the obstacles in metres included)"
                };
                return Err(self.error(
                    &self.agent_field(i, "goal"),
                    format!(
                        "goal {g}{} cannot be reached from start {s}{around}",
                        where_(i)
                    ),
                    "put start and goal in the same connected free area",
                ));
            }
        }
        Ok(())
    }
}

/// Expands `${VAR}` and `${VAR:-default}`; the error is the name of an unset variable. A
/// variable's relative value at the start of a path is made absolute from the current
/// directory; a default stays relative to the scene file.
fn expand_vars(s: &str, vars: &PathVars) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = s;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let Some(end) = after.find('}') else {
            out.push_str(&rest[start..]);
            return Ok(out);
        };
        let inner = &after[..end];
        let (name, default) = match inner.split_once(":-") {
            Some((n, d)) => (n, Some(d)),
            None => (inner, None),
        };
        match (vars.get(name), default) {
            // A relative path in a variable is a path from the current directory, as in a shell.
            (Some(v), _) if Path::new(&v).is_relative() && out.is_empty() => {
                match std::env::current_dir() {
                    Ok(cwd) => out.push_str(&cwd.join(&v).to_string_lossy()),
                    Err(_) => out.push_str(&v),
                }
            }
            (Some(v), _) => out.push_str(&v),
            (None, Some(d)) => out.push_str(d),
            (None, None) => return Err(name.to_string()),
        }
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vars_expand_with_defaults() {
        let mut v = PathVars::default();
        v.0.insert("A".into(), "x".into());
        v.0.insert("ABS".into(), "/data".into());
        assert_eq!(expand_vars("${ABS}/m.map", &v).unwrap(), "/data/m.map");
        assert_eq!(expand_vars("maps/${A}.map", &v).unwrap(), "maps/x.map");
        assert!(expand_vars("${A}/m.map", &v).unwrap().ends_with("x/m.map"));
        assert_eq!(
            expand_vars("${PANOFLEET_SURELY_UNSET:-d}/m", &v).unwrap(),
            "d/m"
        );
        assert_eq!(
            expand_vars("${PANOFLEET_SURELY_UNSET}/m", &v).unwrap_err(),
            "PANOFLEET_SURELY_UNSET"
        );
    }
}
