//! Determinism is a contract: a 64-agent scene hashes to a recorded value after N ticks, the
//! same on every run and for any thread count of the data-parallel systems.

use panofleet::prelude::*;
use panofleet::systems::observation::Observations;

fn scene() -> Scene {
    Scene::from_ron(
        r#"Scene(
            seed: 2024,
            map: Random(height: 48, width: 48, density: 0.25),
            agents: Random(64),
            fov: 9,
            policy: Greedy(),
            max_steps: 100,
        )"#,
        None,
    )
    .unwrap()
}

fn run(threads: usize) -> (u64, u64) {
    let mut sim = Sim::builder(scene())
        .add_plugins(DefaultPlugins)
        .threads(threads)
        .build()
        .unwrap();
    // Observations are the data-parallel part of this tick; turn them on and hash them too.
    sim.world_mut().resource_mut::<ObservationConfig>().enabled = true;
    let mut obs_hash = 0xcbf2_9ce4_8422_2325u64;
    for _ in 0..100 {
        sim.tick();
        // Hashed as the floats the buffer held before it held bytes, so the recorded hash
        // still pins the same values.
        for &v in &sim.resource::<Observations>().data {
            obs_hash = (obs_hash ^ (v as f32).to_bits() as u64).wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
    (sim.world_hash(), obs_hash)
}

/// Recorded once; a change means the simulation's results changed.
const RECORDED_WORLD_HASH: u64 = 0x2ef9_0175_8a6f_6352;

#[test]
fn world_hash_is_recorded_and_independent_of_threads() {
    let one = run(1);
    assert_eq!(one, run(1), "two runs differ");
    assert_eq!(one, run(2), "1 and 2 threads differ");
    assert_eq!(one, run(4), "1 and 4 threads differ");
    assert_eq!(
        one.0, RECORDED_WORLD_HASH,
        "the recorded hash changed: {:#x}",
        one.0
    );
}
