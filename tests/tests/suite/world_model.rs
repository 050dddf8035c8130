//! The world as entities: the occupancy grid follows the obstacle entities, distance tables
//! are recomputed only when the map or a goal changes, robots carry continuous poses, and
//! the physics check reports contacts of robot bodies that the grid rules allow.

use bevy_ecs::prelude::*;
use panofleet::prelude::*;
use panofleet::systems::movement::PhysicalCollision;
use panofleet_tests::*;

fn corner_scene(radius: f32) -> Scene {
    // Agent 0 goes up from (1,1); agent 1 follows from (1,0) into the vacated cell: a legal
    // grid move in which the bodies cut the corner towards each other.
    let text = format!(
        r#"Scene(
            map: Ascii(["....", "....", "....", "...."]),
            agents: Explicit([(start: (1, 1), goal: (0, 1)), (start: (1, 0), goal: (1, 1))]),
            fov: 3,
            policy: Scripted(),
            robot: (radius: {radius}),
            physics: (enabled: true, substeps: 16),
        )"#
    );
    Scene::from_ron(&text, None).unwrap()
}

fn contacts(radius: f32) -> (Vec<PhysicalCollision>, Vec<AgentSnapshot>) {
    let mut sim = scripted_sim(corner_scene(radius), 1);
    sim.world_mut().resource_mut::<Script>().ticks = vec![vec![Action::Up, Action::Right]];
    sim.tick();
    let msgs = sim.world().resource::<Messages<PhysicalCollision>>();
    let found: Vec<PhysicalCollision> = msgs.iter_current_update_messages().copied().collect();
    (found, sim.agents())
}

#[test]
fn large_discs_following_round_a_corner_collide_physically() {
    let (found, agents) = contacts(0.45);
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].agent, 0);
    assert_eq!(agents[0].stats.physical_collisions, 1);
    assert_eq!(agents[1].stats.physical_collisions, 1);
    assert_eq!(
        agents[0].stats.grid_collisions, 0,
        "the grid rules allow the move"
    );
    assert!(agents[0].stats.arrived_at.is_some() && agents[1].stats.arrived_at.is_some());
}

#[test]
fn small_discs_pass_the_corner_without_contact() {
    let (found, agents) = contacts(0.3);
    assert!(found.is_empty(), "{found:?}");
    assert_eq!(agents[0].stats.physical_collisions, 0);
}

#[test]
fn poses_follow_the_cells() {
    let (_, agents) = contacts(0.3);
    // Cell (0, 1) on a 4-row map: x = 1.5, y = 3.5.
    assert_eq!(
        agents[0].pose.position,
        panofleet::engine::glam::Vec2::new(1.5, 3.5)
    );
    assert_eq!(
        agents[1].pose.position,
        panofleet::engine::glam::Vec2::new(1.5, 2.5)
    );
}

#[test]
fn removing_an_obstacle_rebuilds_the_grid_and_the_distance_tables() {
    let scene = Scene::from_ron(
        r#"Scene(
            map: Ascii([".#..", ".#..", "....", "...."]),
            agents: Explicit([(start: (0, 0), goal: (0, 2))]),
            fov: 3,
            policy: Greedy(),
            physics: (enabled: false),
        )"#,
        None,
    )
    .unwrap();
    let mut sim = Sim::builder(scene)
        .add_plugins(DefaultPlugins)
        .build()
        .unwrap();
    sim.tick();
    let v0 = sim.resource::<OccupancyGrid>().version;
    let computed0 = sim.resource::<DistanceTables>().computed_count();
    assert_eq!(
        sim.resource::<GoalDistances>().tables[0].get(Cell::new(0, 0)),
        6
    );
    sim.tick();
    assert_eq!(
        sim.resource::<DistanceTables>().computed_count(),
        computed0,
        "no recompute without a change"
    );
    // Knock down the top wall cell.
    let world = sim.world_mut();
    let mut q = world.query::<(Entity, &Obstacle)>();
    let top = q
        .iter(world)
        .find(|(_, o)| o.shape == ObstacleShape::Cell(Cell::new(0, 1)))
        .map(|(e, _)| e)
        .unwrap();
    world.despawn(top);
    sim.tick();
    assert_eq!(sim.resource::<OccupancyGrid>().version, v0 + 1);
    assert!(sim.resource::<OccupancyGrid>().map.is_free(Cell::new(0, 1)));
    assert_eq!(
        sim.resource::<DistanceTables>().computed_count(),
        computed0 + 1
    );
    let here = sim.agents()[0].position;
    assert_eq!(
        sim.resource::<GoalDistances>().tables[0].get(here),
        here.manhattan(Cell::new(0, 2))
    );
}

#[test]
fn obstacles_in_metres_block_the_cells_they_overlap() {
    let scene = Scene::from_ron(
        r#"Scene(
            map: Ascii([".....", ".....", ".....", ".....", "....."]),
            agents: Explicit([(start: (0, 0), goal: (4, 4))]),
            fov: 3,
            policy: Greedy(),
            obstacles: [
                Box(min: (1.2, 1.2), max: (2.8, 1.8), height: 1.0),
                Circle(center: (4.0, 4.0), radius: 0.3, height: 1.0),
            ],
        )"#,
        None,
    )
    .unwrap();
    let sim = Sim::builder(scene)
        .add_plugins(DefaultPlugins)
        .build()
        .unwrap();
    let map = &sim.resource::<OccupancyGrid>().map;
    // The box spans x 1.2..2.8 (columns 1, 2) and y 1.2..1.8 (row 5 - 1 - 1 = 3).
    assert!(map.is_blocked(Cell::new(3, 1)) && map.is_blocked(Cell::new(3, 2)));
    assert!(!map.is_blocked(Cell::new(3, 3)) && !map.is_blocked(Cell::new(2, 1)));
    // The circle at the corner of four cells overlaps all four.
    for c in [
        Cell::new(0, 3),
        Cell::new(0, 4),
        Cell::new(1, 3),
        Cell::new(1, 4),
    ] {
        assert!(map.is_blocked(c), "{c}");
    }
    assert_eq!(map.blocked().iter().filter(|b| **b).count(), 6);
}

#[test]
fn default_plugins_can_drop_or_replace_a_member() {
    use panofleet::capture::{CapturePlugin, CaptureRig};
    use panofleet::systems::movement::MovementPlugin;
    let text = r#"Scene(
        map: Ascii(["....", "....", "....", "...."]),
        agents: Explicit([(start: (0, 0), goal: (0, 3))]),
        fov: 3,
        policy: Greedy(),
        cameras: [(mount: Agent(0), kind: Perspective(width: 8, height: 6))],
    )"#;
    let scene = Scene::from_ron(text, None).unwrap();
    let with = Sim::builder(scene.clone())
        .add_plugins(DefaultPlugins)
        .build()
        .unwrap();
    assert!(with.world().get_resource::<CaptureRig>().is_some());
    let set = DefaultPlugins.set();
    assert!(set.contains::<CapturePlugin>());
    let mut without = Sim::builder(scene.clone())
        .add_plugins(set.without::<CapturePlugin>())
        .build()
        .unwrap();
    assert!(without.world().get_resource::<CaptureRig>().is_none());
    without.run_to_end();
    assert!(without.episode().solved, "the rest of the set still runs");
    // A member replaced by another plugin: here one that never moves anyone.
    struct Frozen;
    impl Plugin for Frozen {
        fn build(&self, _: &mut SimBuilder) -> Result<(), SimError> {
            Ok(())
        }
    }
    let mut frozen = Sim::builder(scene)
        .add_plugins(DefaultPlugins.set().replace::<MovementPlugin>(Frozen))
        .build()
        .unwrap();
    frozen.run(5);
    assert_eq!(frozen.agents()[0].position, Cell::new(0, 0));
}
