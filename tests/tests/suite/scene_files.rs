//! Every scene shipped in scenes/ loads, validates and builds with its sensors, and runs to
//! the end without them (rendering full-size frames is the capture tests' business).

use panofleet::engine::scene::PathVars;
use panofleet::prelude::*;
use panofleet_tests::*;

#[test]
fn every_shipped_scene_builds_and_runs() {
    // Every map a shipped scene needs is in the repository (a bare clone runs them all).
    let vars = PathVars::default();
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
