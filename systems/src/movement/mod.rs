//! Move stage: the grid step rules (vertex, swap, obstacle and bounds checks, rewards,
//! episode end), the continuous motion of each robot between cell centres, and the
//! physical contact check of robot bodies with rapier2d.

pub mod grid_rules;
pub mod physics;

use bevy_ecs::prelude::*;
use panofleet_engine::motion::MotionSegment;
use panofleet_engine::prelude::*;

pub use grid_rules::{MoveScratch, StepResult, resolve_moves};
pub use physics::{PhysicalCollision, PhysicsWorld};

/// Grid rules, continuous motion and the physical contact check.
///
/// | system | responsibility |
/// |---|---|
/// | `step_agents` | apply the joint action under the reference rules, write rewards and stats |
/// | `plan_motion` | the minimum-jerk segment of each robot for this tick |
/// | `check_physical_contacts` | rapier2d sub-steps along the segments, report contacts |
#[derive(Default)]
pub struct MovementPlugin;

impl Plugin for MovementPlugin {
    fn build(&self, sim: &mut SimBuilder) -> Result<(), SimError> {
        let scene = sim.scene();
        let motion = MotionConfig {
            model: scene.robot.model,
            max_speed: scene.robot.max_speed,
            max_yaw_rate: scene.robot.max_yaw_rate,
            tick_seconds: scene.tick_seconds,
        };
        let physics = PhysicsConfig {
            enabled: scene.physics.enabled,
            substeps: scene.physics.substeps,
        };
        sim.insert_resource(motion);
        sim.insert_resource(physics);
        sim.add_message::<PhysicalCollision>();
        let physics = PhysicsWorld::from_world(sim.world_mut());
        sim.insert_resource(physics);
        sim.add_systems(
            SimSystems::Move,
            (step_agents, plan_motion, physics::check_physical_contacts).chain(),
        );
        Ok(())
    }

    fn name(&self) -> &str {
        "MovementPlugin"
    }
}

/// Applies the actions in [`Actions`] to the agents under the grid rules.
#[allow(clippy::too_many_arguments)]
pub fn step_agents(
    grid: Res<OccupancyGrid>,
    index: Res<AgentIndex>,
    actions: Res<Actions>,
    config: Res<EpisodeConfig>,
    mut state: ResMut<EpisodeState>,
    mut outcome: ResMut<StepOutcome>,
    mut agents: Query<(&AgentId, &mut GridPos, &mut LastAction, &mut EpisodeStats)>,
    mut scratch: Local<MoveScratch>,
    mut result: Local<StepResult>,
) {
    if state.done {
        return;
    }
    resolve_moves(
        &grid.map,
        &index.positions,
        &index.goals,
        &actions.0,
        &config.rewards,
        &mut scratch,
        &mut result,
    );
    let tick = state.tick + 1;
    for (id, mut pos, mut last, mut stats) in &mut agents {
        let i = id.0 as usize;
        let next = result.next[i];
        let action = actions.0[i];
        last.0 = Some(action);
        if action == Action::Stay {
            stats.waits += 1;
        } else if result.reverted[i] {
            stats.grid_collisions += 1;
        } else {
            stats.moves += 1;
        }
        stats.reward += result.rewards[i];
        if next == index.goals[i] {
            if stats.arrived_at.is_none() {
                stats.arrived_at = Some(tick);
            }
            if pos.0 != next {
                stats.goals_reached += 1;
            }
        } else {
            stats.arrived_at = None;
        }
        if pos.0 != next {
            pos.0 = next;
        }
    }
    outcome.from.clone_from(&index.positions);
    outcome.rewards.clone_from(&result.rewards);
    outcome.reverted.clone_from(&result.reverted);
    state.tick = tick;
    state.solved = result.all_on_goal;
    let ended = match config.end {
        EpisodeEnd::AllOnGoals => result.all_on_goal,
        EpisodeEnd::TickBudget => false,
        EpisodeEnd::Coverage(_) => state.target_reached,
    };
    state.done = ended || tick >= config.max_steps;
}

/// Plans each robot's continuous motion from its pose to its (new) cell's centre; the pose
/// at the end of the tick becomes the agent's pose.
pub fn plan_motion(
    world_cfg: Res<WorldConfig>,
    motion_cfg: Res<MotionConfig>,
    mut agents: Query<(&GridPos, &mut Pose, &mut Velocity, &mut MotionSegment)>,
) {
    for (pos, mut pose, mut vel, mut seg) in &mut agents {
        let target = world_cfg.cell_center(pos.0);
        *seg = MotionSegment::plan(
            *pose,
            target,
            motion_cfg.model,
            motion_cfg.max_speed,
            motion_cfg.max_yaw_rate,
        );
        *pose = seg.end_pose();
        *vel = Velocity::default();
    }
}
