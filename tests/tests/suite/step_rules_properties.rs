//! Properties of the grid rules over random maps and random joint actions: no two agents
//! ever share a cell, no swap ever happens, and every move is to a free 4-neighbour.

use panofleet::engine::map::generate_instance;
use panofleet::engine::rng::stream;
use panofleet::prelude::*;
use panofleet_tests::*;
use rand::RngExt;

#[test]
fn random_actions_never_break_the_rules() {
    let mut checked_moves = 0u64;
    let mut reverted = 0u64;
    for case in 0..40u64 {
        let mut rng = stream(case, "property.instance", 0);
        let size = 6 + (case % 10) as u32;
        let density = [0.0, 0.1, 0.2, 0.3][(case % 4) as usize];
        let agents = 2 + (rng.random_range(0..(size * size / 4) as u64) as usize);
        let Ok((map, placement)) = generate_instance(size, size, density, agents, &mut rng) else {
            continue;
        };
        let mut scene = Scene::from_instance(
            "property",
            Instance {
                map: map.clone(),
                agents: placement,
            },
            PolicySpec::parse("Scripted()").unwrap(),
        );
        scene.fov = Fov::new(3).unwrap();
        scene.physics.enabled = false;
        scene.max_steps = 60;
        let mut sim = scripted_sim(scene, 1);
        let n = agents;
        let mut action_rng = stream(case, "property.actions", 0);
        sim.world_mut().resource_mut::<Script>().ticks = (0..60)
            .map(|_| {
                (0..n)
                    .map(|_| Action::from_index(action_rng.random_range(0..5u32) as usize).unwrap())
                    .collect()
            })
            .collect();
        loop {
            let before: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
            if !sim.tick() {
                break;
            }
            let after: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
            let mut seen = std::collections::HashSet::new();
            for i in 0..n {
                assert!(
                    seen.insert(after[i]),
                    "case {case}: two agents on {}",
                    after[i]
                );
                assert!(
                    map.is_free(after[i]),
                    "case {case}: agent {i} on a blocked cell"
                );
                assert!(
                    before[i].manhattan(after[i]) <= 1,
                    "case {case}: agent {i} jumped"
                );
                if before[i] != after[i] {
                    checked_moves += 1;
                    for j in 0..n {
                        assert!(
                            !(j != i && before[j] == after[i] && after[j] == before[i]),
                            "case {case}: agents {i} and {j} swapped"
                        );
                    }
                }
            }
            reverted += sim
                .resource::<StepOutcome>()
                .reverted
                .iter()
                .filter(|r| **r)
                .count() as u64;
        }
    }
    // The random actions must actually exercise both moves and conflicts.
    assert!(checked_moves > 1000, "{checked_moves} moves");
    assert!(reverted > 1000, "{reverted} reversions");
}
