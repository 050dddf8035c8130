//! A wrong scene gets an error naming the file, line:column, the field and what was
//! expected — never a panic.

use panofleet::prelude::*;

const GOOD: &str = r#"Scene(
    map: Ascii([
        ".....",
        ".@...",
        ".....",
        "...@.",
        ".....",
    ]),
    agents: Explicit([
        (start: (0, 0), goal: (4, 4)),
        (start: (4, 0), goal: (0, 4)),
    ]),
    fov: 3,
    policy: Greedy(),
)"#;

fn build(text: &str) -> Result<Sim, SimError> {
    let scene = Scene::from_ron(text, Some("bad.ron".into()))?;
    Sim::builder(scene).add_plugins(DefaultPlugins).build()
}

fn error_of(text: &str) -> String {
    match build(text) {
        Ok(_) => panic!("the scene should be rejected:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn assert_names(e: &str, location: &str, words: &[&str]) {
    assert!(
        e.starts_with(&format!("bad.ron:{location}:")),
        "location {location} missing in: {e}"
    );
    for w in words {
        assert!(e.contains(w), "{w:?} missing in: {e}");
    }
}

#[test]
fn the_reference_scene_builds() {
    build(GOOD).unwrap();
}

#[test]
fn unknown_policy_lists_the_known_ones() {
    let e = error_of(&GOOD.replace("Greedy()", "Telepathy()"));
    assert_names(
        &e,
        "14:5",
        &["`policy`", "unknown policy `Telepathy`", "Greedy"],
    );
}

#[test]
fn even_fov_is_rejected() {
    let e = error_of(&GOOD.replace("fov: 3", "fov: 4"));
    assert_names(&e, "13:10", &["`fov`", "odd"]);
}

#[test]
fn fov_not_smaller_than_the_map_is_rejected() {
    let e = error_of(&GOOD.replace("fov: 3", "fov: 5"));
    assert_names(&e, "13:5", &["`fov`", "smaller than the map (5x5)"]);
}

#[test]
fn start_on_an_obstacle_is_rejected() {
    let e = error_of(&GOOD.replace("(start: (0, 0)", "(start: (1, 1)"));
    assert_names(&e, "10:10", &["`agents[0].start`", "on an obstacle"]);
}

#[test]
fn goal_outside_the_map_is_rejected() {
    let e = error_of(&GOOD.replace("goal: (0, 4)", "goal: (0, 9)"));
    assert_names(&e, "11:25", &["`agents[1].goal`", "outside the 5x5 map"]);
}

#[test]
fn two_agents_on_one_cell_are_rejected() {
    let e = error_of(&GOOD.replace("(start: (4, 0)", "(start: (0, 0)"));
    assert_names(&e, "11:10", &["`agents[1].start`", "both start on (0, 0)"]);
}

#[test]
fn unreachable_goal_is_rejected() {
    let walled = GOOD.replace(
        "\"...@.\",\n        \".....\",",
        "\"...@@\",\n        \"...@.\",",
    );
    let e = error_of(&walled);
    assert_names(&e, "10:25", &["`agents[0].goal`", "cannot be reached"]);
}

#[test]
fn missing_map_file_names_the_file() {
    let text = GOOD.replace(
        "Ascii([\n        \".....\",\n        \".@...\",\n        \".....\",\n        \"...@.\",\n        \".....\",\n    ])",
        "File(\"maps/nowhere.map\")",
    );
    let e = error_of(&text);
    assert_names(&e, "2:5", &["`map`", "nowhere.map", "No such file"]);
}

#[test]
fn unknown_field_is_a_syntax_error_with_the_fields_listed() {
    let e = error_of(&GOOD.replace("fov: 3,", "fov: 3,\n    speeed: 2,"));
    assert_names(&e, "14:5", &["speeed", "`max_steps`"]);
}

#[test]
fn malformed_ron_names_the_place() {
    let e = error_of(&GOOD.replace(
        "(start: (0, 0), goal: (4, 4)),",
        "(start: (0, 0) goal: (4, 4)),",
    ));
    assert!(e.starts_with("bad.ron:10:"), "{e}");
}

#[test]
fn missing_agents_are_reported() {
    let text = GOOD.replace("agents: Explicit([\n        (start: (0, 0), goal: (4, 4)),\n        (start: (4, 0), goal: (0, 4)),\n    ]),\n", "");
    let e = error_of(&text);
    assert!(e.contains("the scene has no agents"), "{e}");
}

#[test]
fn tick_too_short_for_the_robot_is_rejected() {
    let e = error_of(&GOOD.replace("fov: 3,", "fov: 3,\n    tick_seconds: 0.1,"));
    assert_names(&e, "14:5", &["`tick_seconds`", "raise tick_seconds"]);
}

#[test]
fn bad_policy_settings_point_at_the_policy() {
    let e = error_of(&GOOD.replace("Greedy()", "Greedy(wait: 1)"));
    assert_names(&e, "14:5", &["`policy`", "Greedy settings"]);
}

#[test]
fn bad_map_character_names_row_and_column() {
    let e = error_of(&GOOD.replace("\".@...\"", "\".@x..\""));
    assert!(
        e.starts_with("bad.ron (inline map):4:12:") && e.contains("'x' at row 1, column 2"),
        "{e}"
    );
}
