//! The scenario test shown in the README, so that it keeps working.

use panofleet_tests::repo_root;

#[test]
fn robots_cross_the_flat_without_touching() {
    let scene = repo_root().join("scenes/indoor-room.ron");
    let mut sim = panofleet::testkit::load(&scene).unwrap();
    sim.run_to_end();
    let summary = panofleet::testkit::summarize(&mut sim);
    assert_eq!(summary.physical_collisions, 0);
    assert!(sim.agents().iter().all(|a| a.stats.moves > 0));
    let mut again = panofleet::testkit::load(&scene).unwrap();
    again.run_to_end();
    assert_eq!(sim.world_hash(), again.world_hash());
}
