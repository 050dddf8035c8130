//! The DCC policy as the engine runs it: Q-values bit-identical for 1 and 2 threads, every
//! FOV of the thesis's study runs as a real network, the broadcast switch, ε-greedy streams,
//! the hidden state's reset at episode start, and the errors for unusable weights and settings.

use panofleet::dcc::{DccRuntime, DccWeights, HiddenState};
use panofleet::prelude::*;

fn temp_weights(fov: u32, seed: u64) -> std::path::PathBuf {
    // Tests run in parallel: one writer at a time.
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let dir = std::env::temp_dir().join(format!("panofleet-dcc-test-{}", std::process::id()));
    let path = dir.join(format!("fov{fov}-seed{seed}.safetensors"));
    if !path.exists() {
        DccWeights::random(Fov::new(fov).unwrap(), seed)
            .save(&path)
            .unwrap();
    }
    path
}

fn scene(fov: u32, policy: &str, agents: usize) -> String {
    format!(
        "Scene(seed: 3, map: Random(height: 24, width: 24, density: 0.2), agents: Random({agents}), fov: {fov}, \
         observation_boundary: Free, policy: {policy}, max_steps: 64, physics: (enabled: false))"
    )
}

fn sim(text: &str, threads: usize) -> Result<Sim, SimError> {
    panofleet::testkit::build(Scene::from_ron(text, None)?, threads)
}

fn dcc(fov: u32, extra: &str) -> String {
    format!(
        "Dcc(weights: {:?}, fov: {fov}{extra})",
        temp_weights(fov, 1).to_str().unwrap()
    )
}

#[test]
fn dcc_q_values_are_bit_identical_for_one_and_two_threads() {
    let text = scene(9, &dcc(9, ""), 40);
    let mut one = sim(&text, 1).unwrap();
    let mut two = sim(&text, 2).unwrap();
    let mut samples = 0;
    for t in 0..12 {
        one.tick();
        two.tick();
        let (a, b) = (one.resource::<DccRuntime>(), two.resource::<DccRuntime>());
        let bits = |q: &[f32]| q.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(a.q_values()),
            bits(b.q_values()),
            "Q-values at tick {t}"
        );
        assert_eq!(a.pairs(), b.pairs(), "pairs at tick {t}");
        samples += a.samples();
        assert_eq!(one.world_hash(), two.world_hash(), "world at tick {t}");
    }
    // The batch held counterfactual copies (more than one chunk), so the split was exercised.
    assert!(samples > 12 * 40, "only {samples} samples");
}

#[test]
fn dcc_every_fov_of_the_study_runs_as_its_own_network() {
    for fov in [3, 5, 7, 11] {
        let mut s =
            sim(&scene(fov, &dcc(fov, ""), 12), 1).unwrap_or_else(|e| panic!("fov {fov}: {e}"));
        s.run(4);
        let rt = s.resource::<DccRuntime>();
        assert_eq!(rt.network().architecture().fov.side(), fov);
        assert_eq!(
            rt.network().architecture().conv_channels.len(),
            ((fov - 1) / 2) as usize
        );
        assert_eq!(rt.q_values().len(), 12 * 5);
        assert!(rt.q_values().iter().all(|q| q.is_finite()), "fov {fov}");
    }
}

#[test]
fn dcc_broadcast_talks_to_at_most_three_agents_in_view_without_counterfactuals() {
    let mut s = sim(&scene(9, &dcc(9, ", communication: Broadcast"), 40), 1).unwrap();
    let mut total = 0;
    for _ in 0..6 {
        s.tick();
        let rt = s.resource::<DccRuntime>();
        assert_eq!(rt.samples(), 40, "broadcast encodes each agent once");
        let mut per_agent = [0usize; 40];
        for &(i, _) in rt.pairs() {
            per_agent[i as usize] += 1;
        }
        assert!(per_agent.iter().all(|&c| c <= 3));
        total += rt.pairs().len();
    }
    assert!(total > 0, "40 agents on 24×24 see each other");
}

#[test]
fn dcc_epsilon_greedy_is_seeded_and_explores() {
    let text = scene(5, &dcc(5, ", epsilon: 1.0"), 10);
    let run = |text: &str| {
        let mut s = sim(text, 1).unwrap();
        s.run(8);
        s.world_hash()
    };
    assert_eq!(run(&text), run(&text));
    assert_ne!(run(&text), run(&scene(5, &dcc(5, ""), 10)));
}

#[test]
fn dcc_hidden_state_starts_from_zero_whatever_the_components_hold() {
    let text = scene(5, &dcc(5, ""), 10);
    let mut clean = sim(&text, 1).unwrap();
    let mut dirty = sim(&text, 1).unwrap();
    let world = dirty.world_mut();
    let mut q = world.query::<&mut HiddenState>();
    for mut h in q.iter_mut(world) {
        h.0.fill(0.7);
    }
    clean.tick();
    dirty.tick();
    assert_eq!(
        clean.resource::<DccRuntime>().q_values(),
        dirty.resource::<DccRuntime>().q_values()
    );
}

#[test]
fn dcc_without_shipped_weights_names_the_path_and_how_to_get_weights() {
    let e = sim(&scene(13, "Dcc()", 4), 1)
        .err()
        .expect("no weights are shipped for fov 13")
        .to_string();
    assert!(e.contains("fov13.safetensors"), "{e}");
    assert!(e.contains("init_weights") && e.contains("weights:"), "{e}");
}

#[test]
fn dcc_weights_for_another_fov_are_refused_naming_both() {
    let text = scene(
        9,
        &format!("Dcc(weights: {:?})", temp_weights(5, 1).to_str().unwrap()),
        4,
    );
    let e = sim(&text, 1)
        .err()
        .expect("fov 5 weights in a fov 9 scene")
        .to_string();
    assert!(
        e.contains("fov 5") && e.contains("fov 9") && e.contains("policy"),
        "{e}"
    );
}

#[test]
fn dcc_settings_that_contradict_the_scene_are_refused() {
    let e = sim(&scene(9, "Dcc(fov: 5)", 4), 1)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("scene's fov is 9"), "{e}");
    let e = sim(&scene(9, "Dcc(epsilon: 2.0)", 4), 1)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("epsilon"), "{e}");
    let e = sim(&scene(9, "Dcc(weight: \"x\")", 4), 1)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("bad Dcc settings"), "{e}");
    let missing = std::env::temp_dir().join("panofleet-no-such-weights.safetensors");
    let e = sim(
        &scene(
            9,
            &format!("Dcc(weights: {:?})", missing.to_str().unwrap()),
            4,
        ),
        1,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("panofleet-no-such-weights.safetensors"), "{e}");
}

#[test]
fn dcc_a_corrupted_weight_file_is_an_error_not_a_panic() {
    let path = std::env::temp_dir().join(format!(
        "panofleet-dcc-corrupt-{}.safetensors",
        std::process::id()
    ));
    std::fs::write(&path, b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all").unwrap();
    let e = sim(
        &scene(9, &format!("Dcc(weights: {:?})", path.to_str().unwrap()), 4),
        1,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("not a safetensors file"), "{e}");
    let _ = std::fs::remove_file(&path);
}
