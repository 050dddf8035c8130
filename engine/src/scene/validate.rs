//! Checks of a scene's settings that parsing alone cannot make and that do not need the map:
//! episode, world geometry, robot body and motion, physics, obstacles in metres, rewards,
//! IMUs and cameras. Each error is located at its field.

use super::SceneError;
use super::model::{ObstacleSpec, Scene};
use crate::limits;
use crate::resources::{EpisodeEnd, GoalSource, RobotModel};

impl Scene {
    /// Checks the settings that do not need the map (done at load; call it again after
    /// changing a loaded scene's fields, e.g. `max_steps` from a command-line flag).
    pub fn validate_settings(&self) -> Result<(), SceneError> {
        self.validate_episode()?;
        self.validate_world()?;
        self.validate_robot()?;
        self.validate_obstacles()?;
        self.validate_rewards()?;
        self.validate_end()?;
        self.validate_goals()
    }

    /// Lifelong goals run a tick budget (every arrival brings a new goal, so the fleet never
    /// stands on all of its goals at once) and leave goal-giving to no mission.
    fn validate_goals(&self) -> Result<(), SceneError> {
        if self.goals != GoalSource::Lifelong {
            return Ok(());
        }
        if self.end != EpisodeEnd::TickBudget {
            return Err(self.error(
                "goals",
                "lifelong goals need the episode to run its tick budget",
                "add `end: TickBudget` (and set `max_steps`)",
            ));
        }
        if self.mission.is_some() {
            return Err(self.error(
                "goals",
                "the mission already hands out the goals",
                "drop `goals: Lifelong` or the `mission`",
            ));
        }
        Ok(())
    }

    /// A coverage end: a share of the surface, measured by a mission on a map. (The `mission`
    /// and `mapping` sections themselves are checked by the plugins that own them.)
    fn validate_end(&self) -> Result<(), SceneError> {
        let EpisodeEnd::Coverage(c) = self.end else {
            return Ok(());
        };
        if !(c > 0.0 && c <= 1.0) {
            return Err(self.error(
                "end",
                format!("a coverage target is a share of the surface in (0, 1], found {c}"),
                "use e.g. end: Coverage(0.95)",
            ));
        }
        if self.mission.is_none() {
            return Err(self.error(
                "end",
                "a coverage target needs a mission that measures coverage",
                "add `mission: Explore()` (and `mapping: ()`), or use end: TickBudget",
            ));
        }
        if self.mapping.is_none() {
            return Err(self.error(
                "mapping",
                "a coverage target is measured on the fleet's map, but the scene does not map",
                "add `mapping: ()` and cameras on the robots",
            ));
        }
        Ok(())
    }

    /// Episode length.
    fn validate_episode(&self) -> Result<(), SceneError> {
        if self.max_steps == 0 {
            return Err(self.error("max_steps", "max_steps must be at least 1", "use e.g. 256"));
        }
        if self.max_steps > limits::MAX_STEPS {
            return Err(self.error(
                "max_steps",
                format!(
                    "max_steps {} is more than the limit of {} ticks",
                    self.max_steps,
                    limits::MAX_STEPS
                ),
                "use a shorter episode, e.g. 256",
            ));
        }
        Ok(())
    }

    /// Cell size, tick length, room and wall heights.
    fn validate_world(&self) -> Result<(), SceneError> {
        if !(self.cell_size > 0.0 && self.cell_size.is_finite()) {
            return Err(self.error(
                "cell_size",
                format!(
                    "cell_size must be a positive number of metres, found {}",
                    self.cell_size
                ),
                "use e.g. 1.0",
            ));
        }
        if !(self.tick_seconds > 0.0 && self.tick_seconds.is_finite()) {
            return Err(self.error(
                "tick_seconds",
                format!("tick_seconds must be positive, found {}", self.tick_seconds),
                "use e.g. 1.0",
            ));
        }
        if self.tick_seconds > limits::TICK_SECONDS {
            return Err(self.error(
                "tick_seconds",
                format!(
                    "tick_seconds {} is more than the limit of {} s",
                    self.tick_seconds,
                    limits::TICK_SECONDS
                ),
                "use e.g. 1.0",
            ));
        }
        if !(self.room_height > 0.0 && self.room_height.is_finite()) {
            return Err(self.error(
                "room_height",
                "room_height must be positive",
                "use e.g. 2.5 (metres)",
            ));
        }
        if let Some(h) = self.walls.height
            && !(h > 0.0 && h.is_finite())
        {
            return Err(self.error(
                "walls.height",
                "wall height must be positive",
                "use e.g. 2.5 (metres)",
            ));
        }
        Ok(())
    }

    /// The robot body, its speeds against the tick, and the physics check.
    fn validate_robot(&self) -> Result<(), SceneError> {
        let r = &self.robot;
        if !(r.radius > 0.0 && r.radius < self.cell_size) {
            return Err(self.error(
                "robot.radius",
                format!(
                    "the robot radius must be in (0, cell_size = {}) metres, found {}",
                    self.cell_size, r.radius
                ),
                "use e.g. 0.3 for 1 m cells",
            ));
        }
        if !(r.height > 0.0 && r.height.is_finite()) {
            return Err(self.error(
                "robot.height",
                "the robot height must be positive",
                "use e.g. 0.5 (metres)",
            ));
        }
        if !(r.max_speed > 0.0 && r.max_speed.is_finite()) {
            return Err(self.error(
                "robot.max_speed",
                format!(
                    "max_speed must be a positive finite speed, found {}",
                    r.max_speed
                ),
                "use e.g. 2.0 (m/s)",
            ));
        }
        if !(r.max_yaw_rate > 0.0 && r.max_yaw_rate.is_finite()) {
            return Err(self.error(
                "robot.max_yaw_rate",
                format!(
                    "max_yaw_rate must be a positive finite rate, found {}",
                    r.max_yaw_rate
                ),
                "use e.g. 6.28 (rad/s)",
            ));
        }
        let needed = crate::motion::tick_seconds_needed(
            r.model,
            self.cell_size,
            r.max_speed,
            r.max_yaw_rate,
        );
        if self.tick_seconds < needed {
            let what = match r.model {
                RobotModel::Holonomic => "a move of one cell",
                RobotModel::DifferentialDrive => "a half turn plus a move of one cell",
            };
            return Err(self.error(
                "tick_seconds",
                format!("{what} takes {needed:.3} s at max_speed {} m/s and max_yaw_rate {} rad/s, longer than the tick ({} s)", r.max_speed, r.max_yaw_rate, self.tick_seconds),
                format!("raise tick_seconds to at least {needed:.3} or raise the robot's speeds"),
            ));
        }
        if self.physics.enabled && self.physics.substeps == 0 {
            return Err(self.error(
                "physics.substeps",
                "substeps must be at least 1",
                "use e.g. 8",
            ));
        }
        if self.physics.substeps > limits::SUBSTEPS {
            return Err(self.error(
                "physics.substeps",
                format!(
                    "{} substeps a tick are more than the limit of {}",
                    self.physics.substeps,
                    limits::SUBSTEPS
                ),
                "use e.g. 8 (contacts of 1 m moves are found with 8 to 32)",
            ));
        }
        Ok(())
    }

    /// Obstacles in metres: corners, radii and heights.
    fn validate_obstacles(&self) -> Result<(), SceneError> {
        for (i, o) in self.obstacles.iter().enumerate() {
            let (height, ok, what) = match o {
                ObstacleSpec::Box {
                    min, max, height, ..
                } => (
                    *height,
                    [min.0, min.1, max.0, max.1].iter().all(|v| v.is_finite())
                        && min.0 < max.0
                        && min.1 < max.1,
                    "a box needs finite corners with min < max in x and y",
                ),
                ObstacleSpec::Circle {
                    center,
                    radius,
                    height,
                    ..
                } => (
                    *height,
                    center.0.is_finite()
                        && center.1.is_finite()
                        && *radius > 0.0
                        && radius.is_finite(),
                    "a circle needs a finite centre and a positive finite radius",
                ),
            };
            if !ok {
                return Err(self.error(
                    &format!("obstacles[{i}]"),
                    what,
                    "fix the corners or radius (metres)",
                ));
            }
            if !(height > 0.0 && height.is_finite()) {
                return Err(self.error(
                    &format!("obstacles[{i}].height"),
                    "obstacle height must be positive",
                    "use e.g. 1.0 (metres)",
                ));
            }
        }
        Ok(())
    }

    /// Every reward is a finite number.
    fn validate_rewards(&self) -> Result<(), SceneError> {
        let rw = &self.rewards;
        if [
            rw.step,
            rw.stay_on_goal,
            rw.stay_off_goal,
            rw.collision,
            rw.finish,
        ]
        .iter()
        .any(|v| !v.is_finite())
        {
            return Err(self.error(
                "rewards",
                "rewards must be finite numbers",
                "use numbers such as -0.075",
            ));
        }
        Ok(())
    }
}
