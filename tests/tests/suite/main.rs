//! panofleet's integration tests, one test binary (one link of the whole engine instead of
//! one per file): run one area with `cargo test -p panofleet-tests --test suite <module>::`.

mod bench;
mod capture_cli;
mod capture_frames;
mod cli_run;
mod dcc_parity;
mod dcc_runtime;
mod determinism;
mod docs_commands;
mod explore;
mod fuzz_regressions;
mod golden_env;
mod golden_observations;
mod imu_simulation;
mod learned_planners;
mod mapping_cli;
mod mapping_stage;
mod output_safety;
mod planners;
mod readme_example;
mod render_backprojection;
mod render_projection_golden;
mod robustness;
mod scene_errors;
mod scene_files;
mod step_rules_properties;
mod thetaimu_capture;
mod thetaimu_format;
mod train_cli;
mod trajectory_eval;
mod validation;
mod world_model;
