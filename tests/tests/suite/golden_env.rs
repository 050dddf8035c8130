//! The step semantics reproduce the reference environment bit for bit: positions and rewards
//! after every step of every trace in `golden/env` (tests/data, and ../shared when it is
//! there; adding a file adds a case).

use panofleet::prelude::*;
use panofleet_tests::*;

#[test]
fn golden_env_traces_reproduce_exactly_on_the_shipped_subset() {
    check_env_traces(&shipped_set("golden/env"));
}

#[test]
#[cfg_attr(
    not(shared_data),
    ignore = "needs the full reference data (../shared or $PANOFLEET_SHARED when the tests were built); the shipped subset ran instead"
)]
fn golden_env_traces_reproduce_exactly_on_the_full_set() {
    check_env_traces(&full_set("golden/env"));
}

/// Every trace in `dir` step by step.
fn check_env_traces(dir: &std::path::Path) {
    let files = files_with_extension(dir, "json");
    assert!(!files.is_empty(), "no traces in golden/env");
    for file in files {
        let trace = read_json(&file);
        let steps = trace["steps"].as_array().unwrap();
        let mut sim = scripted_sim(
            scene_for_trace(&trace, Fov::new(3).unwrap(), Boundary::Free),
            1,
        );
        sim.world_mut().resource_mut::<Script>().ticks =
            steps.iter().map(|s| actions(&s["actions"])).collect();
        for (t, step) in steps.iter().enumerate() {
            let before: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
            assert_eq!(
                before,
                cells(&step["positions_before"]),
                "{}: positions before step {t}",
                file.display()
            );
            assert!(
                sim.tick(),
                "{}: episode ended early at step {t}",
                file.display()
            );
            let after: Vec<Cell> = sim.agents().iter().map(|a| a.position).collect();
            assert_eq!(
                after,
                cells(&step["positions_after"]),
                "{}: positions after step {t}",
                file.display()
            );
            let want = rewards(&step["rewards"]);
            assert_eq!(
                sim.resource::<StepOutcome>().rewards,
                want,
                "{}: rewards of step {t}",
                file.display()
            );
            assert_eq!(
                sim.episode().solved,
                step["done"].as_bool().unwrap(),
                "{}: done at step {t}",
                file.display()
            );
        }
    }
}
