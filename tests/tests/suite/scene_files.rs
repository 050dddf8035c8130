//! Every scene shipped in scenes/ loads, validates and builds with its sensors, and runs to
//! the end without them (rendering full-size frames is the capture tests' business).

use panofleet::engine::scene::PathVars;
use panofleet::prelude::*;
use panofleet_tests::*;

#[test]
fn every_shipped_scene_builds_and_runs() {
    let shared = shared_dir();
    let mut vars = PathVars::default();
    if let Some(s) = &shared {
        vars.0.insert(
            "PANOFLEET_MAPS".into(),
            s.join("data/movingai/warehouse-10-20-10-2-1")
                .to_string_lossy()
                .into_owned(),
        );
    }
    let scenes = files_with_extension(&repo_root().join("scenes"), "ron");
    assert!(scenes.len() >= 4, "{scenes:?}");
    for path in scenes {
        let scene = Scene::load_with(&path, &vars).unwrap_or_else(|e| panic!("{e}"));
        let mut sim = panofleet::testkit::build(scene, 1)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let ticks = sim.run(3);
        assert_eq!(ticks, 3, "{}", path.display());
    }
}
