//! Hostile input and concurrent runs, end to end through the command line: sizes that
//! overflow, closed pipes and full devices, two runs into one folder, special files as
//! outputs, obstacles against starts and goals, resume after damage, merges of missing
//! shards, bad weights, silently accepted settings, unbounded work, a killed run's leftovers.
//! No panic, no hang, no lost record, no silently wrong result. Where a case concerns one
//! module alone, its unit test sits beside that module (named in the comments).
//!
//! One file over the usual size on purpose: every case shares the helpers at the top (small
//! scenes, child processes with broken outputs, bench arguments), and the cases read as one
//! list of what the engine refuses and what it survives.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use panofleet::prelude::*;
use panofleet_cli::{CliError, exit_code, run_with_args, run_with_args_to};
use panofleet_tests::repo_root;

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("panofleet-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A scene's text with `map`, `agents` and extra fields.
fn scene_text(map: &str, agents: &str, extra: &str) -> String {
    format!(
        "Scene(\n    map: {map},\n    agents: {agents},\n    fov: 3,\n    policy: Greedy(),\n{extra}\n)\n"
    )
}

const ROOM: &str = r#"Ascii([
        "........",
        "........",
        "........",
        "........",
        "........",
        "........",
    ])"#;

fn load_err(text: &str) -> String {
    let scene = match Scene::from_ron(text, Some(PathBuf::from("hostile.ron"))) {
        Ok(s) => s,
        Err(e) => return e.to_string(),
    };
    match Sim::builder(scene)
        .add_plugins(panofleet::DefaultPlugins)
        .build()
    {
        Ok(_) => panic!("the scene was accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn bench_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "panofleet",
        "bench",
        "--suite",
        "random",
        "--size",
        "8",
        "--agents",
        "2",
        "--instances",
        "4",
        "--policy",
        "greedy",
        "--fov",
        "3",
        "--no-plots",
        "--quiet",
        "--jobs",
        "1",
        "--out",
    ]
    .iter()
    .map(|a| a.to_string())
    .collect();
    v.push(s(out));
    v.extend(extra.iter().map(|a| a.to_string()));
    v
}

fn records(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("episodes.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A capture scene small enough for a test: one low-resolution 360° camera.
fn capture_scene(dir: &Path) -> PathBuf {
    let text = scene_text(
        ROOM,
        "Explicit([(start: (1, 1), goal: (4, 6))])",
        "    max_steps: 5,\n    cameras: [(name: \"theta\", mount: Agent(0), every: Ticks(1), kind: Erp(width: 64, height: 32, views: None))],",
    );
    let p = dir.join("capture.ron");
    std::fs::write(&p, text).unwrap();
    p
}

/// A Theta-IMU scene small enough for a test.
fn thetaimu_scene(dir: &Path) -> PathBuf {
    let text = scene_text(
        ROOM,
        "Explicit([(start: (1, 1), goal: (4, 6))])",
        "    max_steps: 4,\n    imus: [(preset: PhoneGrade)],\n    cameras: [(mount: Agent(0), every: Hz(2), kind: Erp(width: 64, height: 32, views: None))],",
    );
    let p = dir.join("thetaimu.ron");
    std::fs::write(&p, text).unwrap();
    p
}

// ---------------------------------------------------------------------------------------
// Sizes that overflow u32 (also engine/src/map/random.rs
//    `a_map_whose_cell_count_overflows_u32_is_an_error_not_a_panic`).

#[test]
fn a_random_map_of_65536_by_65536_is_a_located_error_not_a_panic() {
    let e = load_err(&scene_text(
        "Random(height: 65536, width: 65536, density: 0.3)",
        "Random(4)",
        "",
    ));
    assert!(
        e.starts_with("hostile.ron:2:") && e.contains("4294967296 cells") && e.contains("limit"),
        "{e}"
    );
}

#[test]
fn a_value_written_without_its_field_names_says_so() {
    let e = load_err(&scene_text("Random(65536, 65536, 0.3)", "Random(4)", ""));
    assert!(
        e.starts_with("hostile.ron:2:")
            && e.contains("expected a field name, found the value")
            && e.contains("Random(height: 40, width: 40, density: 0.3)"),
        "{e}"
    );
}

// --instances u64::MAX (also src/bench/spec.rs
//    `huge_instance_sets_are_refused_before_they_are_stored`).

#[test]
fn instances_up_to_u64_max_are_refused_before_anything_is_allocated() {
    let dir = out_dir("instances");
    for set in ["18446744073709551615", "0..=18446744073709551615"] {
        let mut args = bench_args(&dir.join("out"), &[]);
        let at = args.iter().position(|a| a == "--instances").unwrap();
        args[at + 1] = set.into();
        let e = run_with_args(args).unwrap_err().to_string();
        assert!(
            e.contains("--instances") && e.contains("limit"),
            "{set}: {e}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

// Closed pipes and full devices, for every command that prints.

/// The command line as a child process (the test crate's copy of the binary).
fn cli() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_panofleet-cli"));
    c.current_dir(repo_root()).stdin(Stdio::null());
    c
}

/// Runs `args` with a standard output whose reader has gone away before anything is
/// printed.
fn with_closed_stdout(args: &[String]) -> Output {
    let mut child = cli()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    child.wait_with_output().unwrap()
}

/// Runs `args` with standard output on /dev/full (every write fails: no space left).
fn with_full_stdout(args: &[String]) -> Option<Output> {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .ok()?;
    Some(
        cli()
            .args(args)
            .stdout(full)
            .stderr(Stdio::piped())
            .output()
            .unwrap(),
    )
}

fn check_pipe_and_full(what: &str, args: impl Fn(&str) -> Vec<String>) {
    let out = with_closed_stdout(&args("pipe"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(0) && !err.contains("panicked"),
        "{what} into a closed pipe: {:?}\n{err}",
        out.status
    );
    if let Some(out) = with_full_stdout(&args("full")) {
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code() == Some(2)
                && err.contains("cannot write to standard output")
                && !err.contains("panicked"),
            "{what} onto a full device: {:?}\n{err}",
            out.status
        );
    }
}

#[test]
fn a_closed_pipe_ends_quietly_and_a_full_device_is_a_clear_error() {
    let dir = out_dir("pipes");
    check_pipe_and_full("run", |_| {
        vec!["run".into(), "scenes/quickstart.ron".into()]
    });
    check_pipe_and_full("bench", |tag| bench_args(&dir.join(tag), &[])[1..].to_vec());
    check_pipe_and_full("merge", |tag| {
        vec![
            "merge".into(),
            "--no-plots".into(),
            "--out".into(),
            s(&dir.join(format!("merged-{tag}"))),
            s(&dir.join(tag)),
        ]
    });
    let scene = capture_scene(&dir);
    check_pipe_and_full("capture", |tag| {
        vec![
            "capture".into(),
            s(&scene),
            "--quiet".into(),
            "--gt-density".into(),
            "0".into(),
            "--out".into(),
            s(&dir.join(format!("capture-{tag}"))),
        ]
    });
    let scene = thetaimu_scene(&dir);
    check_pipe_and_full("thetaimu", |tag| {
        vec![
            "thetaimu".into(),
            s(&scene),
            "--video-start".into(),
            "0".into(),
            "--out".into(),
            s(&dir.join(format!("thetaimu-{tag}"))),
        ]
    });
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A writer whose reader goes away after `after` bytes, or whose device is full.
struct Failing {
    after: usize,
    kind: std::io::ErrorKind,
}

impl std::io::Write for Failing {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.after < buf.len() {
            return Err(self.kind.into());
        }
        self.after -= buf.len();
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn output_errors_are_values_and_only_a_closed_pipe_is_quiet() {
    let args = [
        "panofleet",
        "run",
        "scenes/quickstart.ron",
        "--max-steps",
        "3",
    ];
    let run = |kind| {
        run_with_args_to(
            args.iter()
                .map(|a| a.replace("scenes/", &format!("{}/scenes/", s(&repo_root())))),
            &mut Failing { after: 20, kind },
        )
    };
    let piped = run(std::io::ErrorKind::BrokenPipe);
    assert!(matches!(piped, Err(CliError::Output(_))), "{piped:?}");
    let mut stderr = Vec::new();
    assert_eq!(exit_code(&piped, &mut stderr), 0);
    assert!(stderr.is_empty(), "a closed pipe prints nothing");
    let full = run(std::io::ErrorKind::StorageFull);
    assert_eq!(exit_code(&full, &mut stderr), 2);
    let text = String::from_utf8(stderr).unwrap();
    assert!(text.contains("cannot write to standard output"), "{text}");
}

/// A triangle as an ASCII PLY mesh, moved by `dx` metres.
fn triangle_ply(path: &Path, dx: f32) {
    let text = format!(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n{dx} 0 0\n{} 0 0\n{dx} 1 0\n3 0 1 2\n",
        dx + 1.0
    );
    std::fs::write(path, text).unwrap();
}

/// A mapping scene small enough for a test: [`capture_scene`] with a `mapping` entry.
fn mapping_scene(dir: &Path) -> PathBuf {
    let p = capture_scene(dir);
    let text = std::fs::read_to_string(&p).unwrap().replace(
        "    max_steps: 5,",
        "    max_steps: 3,\n    mapping: (voxel: 0.1),",
    );
    let p = dir.join("mapping.ron");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn the_mapping_commands_end_quietly_on_a_closed_pipe_too() {
    let dir = out_dir("mapping-pipes");
    let (a, b) = (dir.join("a.ply"), dir.join("b.ply"));
    triangle_ply(&a, 0.0);
    triangle_ply(&b, 0.01);
    check_pipe_and_full("eval", |_| vec!["eval".into(), s(&a), s(&b)]);
    let scene = mapping_scene(&dir);
    check_pipe_and_full("reconstruct", |tag| {
        vec![
            "reconstruct".into(),
            s(&scene),
            "--quiet".into(),
            "--out".into(),
            s(&dir.join(format!("recon-{tag}"))),
        ]
    });
    std::fs::remove_dir_all(&dir).unwrap();
}

// Two runs into one folder (also engine/src/io.rs `a_second_lock_is_refused_and_names_the_holder`,
//    `a_dead_holders_lock_is_taken_over`; plugins/dcc-train
//    `a_second_training_into_one_folder_is_refused_while_the_first_runs`).

#[test]
fn two_shards_benched_into_one_folder_at_once_lose_no_record() {
    let dir = out_dir("two-shards");
    let out = dir.join("out");
    let shard = |k: &str| {
        cli()
            .args(&bench_args(&out, &["--shard", k])[1..])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (shard("1/2"), shard("2/2"));
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let mut ok = 0;
    for (k, o) in [("1/2", &a), ("2/2", &b)] {
        let err = String::from_utf8_lossy(&o.stderr);
        if o.status.success() {
            ok += 1;
        } else {
            // Refused at once, with the holder and the fix, while the other one ran.
            assert!(
                err.contains("in use by another run") && err.contains("process "),
                "shard {k}: {err}"
            );
            let again = cli()
                .args(&bench_args(&out, &["--shard", k])[1..])
                .output()
                .unwrap();
            assert!(
                again.status.success(),
                "{}",
                String::from_utf8_lossy(&again.stderr)
            );
        }
    }
    assert!(ok >= 1);
    let recs = records(&out);
    assert_eq!(recs.len(), 4, "every record of both shards is kept");
    assert!(!out.join(panofleet::engine::io::LOCK_FILE).exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bench_capture_thetaimu_merge_and_reconstruct_refuse_a_folder_another_run_holds() {
    let dir = out_dir("held");
    let held = dir.join("held");
    let lock = panofleet::engine::io::FolderLock::acquire(&held).unwrap();
    let e = run_with_args(bench_args(&held, &[]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("in use by another run")
            && e.contains(&format!("process {}", std::process::id())),
        "{e}"
    );
    let scene = capture_scene(&dir);
    let e = run_with_args([
        "panofleet",
        "capture",
        &s(&scene),
        "--quiet",
        "--out",
        &s(&held),
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("in use by another run"), "{e}");
    let scene = thetaimu_scene(&dir);
    let e = run_with_args([
        "panofleet",
        "thetaimu",
        &s(&scene),
        "--video-start",
        "0",
        "--out",
        &s(&held),
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("in use by another run"), "{e}");
    let e = run_with_args([
        "panofleet",
        "merge",
        "--no-plots",
        "--out",
        &s(&held),
        &s(&dir.join("shard-1")),
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("in use by another run"), "{e}");
    let scene = mapping_scene(&dir);
    let e = run_with_args([
        "panofleet",
        "reconstruct",
        &s(&scene),
        "--quiet",
        "--out",
        &s(&held),
    ])
    .unwrap_err()
    .to_string();
    assert!(e.contains("in use by another run"), "{e}");
    drop(lock);
    run_with_args(bench_args(&held, &[])).unwrap();
    assert_eq!(records(&held).len(), 4);
    std::fs::remove_dir_all(&dir).unwrap();
}

// Atomic writes onto special files (also engine/src/io.rs
//    `atomic_writes_follow_links_and_write_through_special_files`).

#[cfg(target_os = "linux")]
#[test]
fn record_onto_a_fifo_writes_through_and_onto_a_symlink_writes_its_target() {
    use std::io::Read;
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    let dir = out_dir("special");
    let scene = s(&repo_root().join("scenes/quickstart.ron"));
    // A symbolic link stays a link; the file it names gets the trajectory.
    let target = dir.join("real.jsonl");
    let link = dir.join("link.jsonl");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    run_with_args(["panofleet", "run", &scene, "--record", &s(&link)]).unwrap();
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::read_to_string(&target)
            .unwrap()
            .contains("panofleet trajectory v1")
    );

    // A FIFO stays a FIFO, and its reader gets the trajectory.
    let fifo = dir.join("pipe.jsonl");
    if !Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|st| st.success())
    {
        return; // no mkfifo here
    }
    // O_NONBLOCK: the reader is open before the run, so the run's open does not wait.
    let mut reader = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(0o4000)
        .open(&fifo)
        .unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let finished = done.clone();
    let drain = std::thread::spawn(move || {
        let mut got = Vec::new();
        let mut buf = [0u8; 65536];
        loop {
            match reader.read(&mut buf) {
                Ok(0) if finished.load(Ordering::SeqCst) => break,
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) => panic!("{e}"),
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        got
    });
    let result = run_with_args(["panofleet", "run", &scene, "--record", &s(&fifo)]);
    done.store(true, Ordering::SeqCst);
    let got = drain.join().unwrap();
    result.unwrap();
    assert!(
        std::fs::metadata(&fifo).unwrap().file_type().is_fifo(),
        "the FIFO was replaced"
    );
    assert!(String::from_utf8_lossy(&got).contains("panofleet trajectory v1"));
    std::fs::remove_dir_all(&dir).unwrap();
}

// Obstacles in metres against starts, goals and reachability.

#[test]
fn a_box_over_a_goal_is_a_located_error_naming_the_box() {
    let text = scene_text(
        ROOM,
        "Explicit([(start: (1, 1), goal: (4, 6))])",
        // Row 4 of 6 is y 1..2; column 6 is x 6..7.
        "    obstacles: [Box(min: (5.5, 1.2), max: (6.5, 1.8), height: 1.0)],",
    );
    let e = load_err(&text);
    assert!(
        e.starts_with("hostile.ron:") && e.contains("agents[0].goal") && e.contains("obstacles[0]"),
        "{e}"
    );
}

#[test]
fn a_goal_walled_off_by_boxes_is_unreachable_not_a_sentinel_bound() {
    // A wall of boxes across column 4 (x 4..5) cuts the room in two.
    let text = scene_text(
        ROOM,
        "Explicit([(start: (1, 1), goal: (4, 6))])",
        "    obstacles: [Box(min: (4.2, 0.0), max: (4.8, 6.0), height: 1.0)],",
    );
    let e = load_err(&text);
    assert!(
        e.contains("cannot be reached") && e.contains("agents[0].goal"),
        "{e}"
    );
}

#[test]
fn random_agents_are_placed_around_the_boxes() {
    // A box over the left half of the room: 24 of its 48 cells.
    let text = scene_text(
        ROOM,
        "Random(10)",
        "    seed: 3,\n    obstacles: [Box(min: (0.1, 0.1), max: (3.9, 5.9), height: 1.0)],",
    );
    for seed in 0..20 {
        let text = text.replace("seed: 3", &format!("seed: {seed}"));
        let scene = Scene::from_ron(&text, None).unwrap();
        let mut sim = Sim::builder(scene)
            .add_plugins(panofleet::DefaultPlugins)
            .build()
            .unwrap();
        let grid = sim.resource::<OccupancyGrid>().map.clone();
        for a in sim.agents() {
            assert!(
                grid.is_free(a.position) && grid.is_free(a.goal),
                "seed {seed}: {a:?}"
            );
        }
        let summary = panofleet::systems::metrics::summarize(&mut sim);
        assert!(summary.soc_lower_bound < u32::MAX as u64);
    }
}

// Capture resume re-renders what is missing or damaged.

#[test]
fn capture_resume_repairs_a_deleted_or_truncated_image() {
    let dir = out_dir("capture-resume");
    let scene = capture_scene(&dir);
    let out = dir.join("out");
    let capture = |resume: bool| {
        let mut args = vec![
            "panofleet".to_string(),
            "capture".into(),
            s(&scene),
            "--quiet".into(),
            "--gt-density".into(),
            "0".into(),
            "--out".into(),
            s(&out),
        ];
        if resume {
            args.push("--resume".into());
        }
        let mut text = Vec::new();
        run_with_args_to(args, &mut text).unwrap();
        String::from_utf8(text).unwrap()
    };
    capture(false);
    let erp = out.join("theta/erp");
    let color = erp.join("color/00000001.jpg");
    let depth = erp.join("depth/00000002.png");
    let labels = erp.join("labels/00000003.png");
    let originals: Vec<Vec<u8>> = [&color, &depth, &labels]
        .iter()
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    std::fs::remove_file(&color).unwrap();
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(&depth)
        .unwrap();
    f.set_len(originals[1].len() as u64 / 2).unwrap();
    drop(f);
    let mut changed = originals[2].clone();
    let last = changed.len() - 1;
    changed[last] ^= 0xff;
    std::fs::write(&labels, &changed).unwrap();
    let text = capture(true);
    assert!(!text.contains(" 0 frames ("), "{text}");
    for (p, original) in [&color, &depth, &labels].iter().zip(&originals) {
        assert_eq!(
            &std::fs::read(p).unwrap(),
            original,
            "{} repaired",
            p.display()
        );
    }
    // Nothing left to repair: a third run renders nothing.
    let text = capture(true);
    assert!(text.contains("written    0 frames"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

// Merge reports missing shards; records carry their sweep settings.

#[test]
fn a_merge_of_one_shard_of_two_reports_the_missing_one() {
    let dir = out_dir("merge-missing");
    let one = dir.join("shard-1");
    run_with_args(bench_args(&one, &["--shard", "1/2"])).unwrap();
    let merged = dir.join("merged");
    let report = panofleet_lab::bench::merge(&merged, std::slice::from_ref(&one), false).unwrap();
    assert_eq!(
        report.missing_shards,
        vec![panofleet_lab::bench::Shard { index: 2, count: 2 }]
    );
    let mut text = Vec::new();
    run_with_args_to(
        [
            "panofleet",
            "merge",
            "--no-plots",
            "--out",
            &s(&dir.join("m2")),
            &s(&one),
        ],
        &mut text,
    )
    .unwrap();
    let text = String::from_utf8(text).unwrap();
    assert!(text.contains("warning: shards 2/2 are missing"), "{text}");
    // The other shard completes the merged folder: nothing is missing any more.
    let two = dir.join("shard-2");
    run_with_args(bench_args(&two, &["--shard", "2/2"])).unwrap();
    let report = panofleet_lab::bench::merge(&merged, std::slice::from_ref(&two), false).unwrap();
    assert!(
        report.missing_shards.is_empty(),
        "{:?}",
        report.missing_shards
    );
    assert_eq!(report.records, 4);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn records_of_other_settings_are_not_reused_when_sweep_json_is_gone() {
    let dir = out_dir("lost-manifest");
    let out = dir.join("out");
    run_with_args(bench_args(&out, &[])).unwrap();
    assert!(records(&out).iter().all(|r| r["physics"] == true));
    std::fs::remove_file(out.join("sweep.json")).unwrap();
    for other in [
        &["--seed", "1"][..],
        &["--no-physics"],
        &["--max-steps", "9"],
    ] {
        let e = run_with_args(bench_args(&out, other))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("episodes.jsonl") && e.contains("another --out folder"),
            "{other:?}: {e}"
        );
    }
    run_with_args(bench_args(&out, &[])).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

// Weights: non-finite values are refused (also plugins/dcc/src/weights.rs
//    `non_finite_weights_are_refused_naming_the_tensor`), the shipped ones are found from the
//    installation, and the summary names the file.

#[test]
fn nan_weights_are_refused_naming_the_tensor() {
    let dir = out_dir("nan-weights");
    let fov = Fov::new(3).unwrap();
    let mut w = panofleet_dcc::DccWeights::random(fov, 0);
    w.get_mut("adv.weight")
        .unwrap()
        .iter_mut()
        .for_each(|v| *v = f32::NAN);
    w.save(&dir.join("nan.safetensors")).unwrap();
    let text = scene_text(ROOM, "Random(2)", "").replace(
        "policy: Greedy()",
        "policy: Dcc(weights: \"nan.safetensors\")",
    );
    std::fs::write(dir.join("nan.ron"), &text).unwrap();
    let e = run_with_args(["panofleet", "run", &s(&dir.join("nan.ron"))])
        .unwrap_err()
        .to_string();
    assert!(e.contains("adv.weight") && e.contains("not finite"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn weights_planted_in_the_working_directory_do_not_shadow_the_shipped_ones() {
    let dir = out_dir("planted");
    let planted = dir.join("plugins/dcc/weights");
    std::fs::create_dir_all(&planted).unwrap();
    panofleet_dcc::DccWeights::random(Fov::new(3).unwrap(), 9)
        .save(&planted.join("fov3.safetensors"))
        .unwrap();
    let scene = s(&repo_root().join("scenes/dcc-40x40-16.ron"));
    let out = cli()
        .current_dir(&dir)
        .args(["run", &scene, "--max-steps", "1"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("weights"))
        .unwrap_or_else(|| panic!("the summary names the weights file:\n{text}"));
    let shipped =
        std::fs::canonicalize(repo_root().join("plugins/dcc/weights/fov3.safetensors")).unwrap();
    assert_eq!(
        line.split_whitespace().nth(1),
        Some(s(&shipped).as_str()),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// Inputs that were silently accepted.

#[test]
fn a_scen_for_another_map_of_the_same_size_is_refused_at_its_line() {
    let dir = out_dir("scen-map");
    let data = repo_root().join("tests/data/movingai");
    let scen = std::fs::read_to_string(data.join("warehouse-10-20-10-2-1-random-1.scen")).unwrap();
    let other = scen.replacen("warehouse-10-20-10-2-1.map", "other-161-63.map", 1);
    std::fs::write(dir.join("other.scen"), other).unwrap();
    let text = scene_text(
        &format!("File(\"{}\")", s(&data.join("warehouse-10-20-10-2-1.map"))),
        "Scen(file: \"other.scen\", count: 4)",
        "",
    );
    std::fs::write(dir.join("s.ron"), &text).unwrap();
    let e = Scene::load(&dir.join("s.ron"))
        .unwrap()
        .instance()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("other.scen:2:") && e.contains("other-161-63.map"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn each_silently_accepted_setting_is_a_located_error() {
    let cases = [
        (
            scene_text(ROOM, "Scen(file: \"x.scen\", count: 0)", ""),
            "agents.count",
        ),
        (
            scene_text(
                ROOM,
                "Random(2)",
                "    imus: [(agents: Agents([0])), (agents: Agents([1, 0]))],",
            ),
            "imus[1].agents",
        ),
        (
            scene_text(
                ROOM,
                "Random(2)",
                "    imus: [(agents: All), (agents: Agents([1]))],",
            ),
            "imus[1].agents",
        ),
        (
            scene_text(ROOM, "Random(2)", "    robot: (max_speed: inf),"),
            "robot.max_speed",
        ),
        (
            scene_text(
                ROOM,
                "Random(2)",
                "    obstacles: [Circle(center: (inf, 1.0), radius: 0.5, height: 1.0)],",
            ),
            "obstacles[0]",
        ),
    ];
    for (text, field) in cases {
        let e = load_err(&text);
        assert!(
            e.starts_with("hostile.ron:") && e.contains(field),
            "{field}: {e}"
        );
    }
}

#[test]
fn video_start_past_the_end_is_an_error() {
    let dir = out_dir("video-start");
    let scene = thetaimu_scene(&dir);
    for start in ["4", "1e12"] {
        let e = run_with_args([
            "panofleet",
            "thetaimu",
            &s(&scene),
            "--video-start",
            start,
            "--out",
            &s(&dir.join("rec")),
        ])
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("--video-start") && e.contains("after it ends"),
            "{e}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_movingai_scen_names_its_file_and_line_and_maps_given_as_files_need_no_data() {
    let dir = out_dir("movingai");
    let data = repo_root().join("tests/data/movingai");
    let map = data.join("warehouse-10-20-10-2-1.map");
    let bench = |scen: &Path| {
        run_with_args([
            "panofleet",
            "bench",
            "--suite",
            "movingai",
            "--data",
            "/nonexistent-panofleet-data",
            "--map",
            &s(&map),
            "--scen",
            &s(scen),
            "--agents",
            "3",
            "--max-steps",
            "8",
            "--no-plots",
            "--quiet",
            "--jobs",
            "1",
            "--out",
            &s(&dir.join("out")),
        ])
    };
    // A map and scenario given as files run without a data folder.
    bench(&data.join("warehouse-10-20-10-2-1-random-1.scen")).unwrap();
    // The third line's start moved off the map.
    let scen = std::fs::read_to_string(data.join("warehouse-10-20-10-2-1-random-1.scen")).unwrap();
    let mut lines: Vec<String> = scen.lines().map(str::to_string).collect();
    let mut f: Vec<String> = lines[2].split('\t').map(str::to_string).collect();
    (f[4], f[5]) = ("999".into(), "999".into());
    lines[2] = f.join("\t");
    let bad = dir.join("warehouse-10-20-10-2-1-random-1.scen");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let e = bench(&bad).unwrap_err().to_string();
    assert!(
        e.contains(&format!("{}:3:", s(&bad))) && !e.contains("--policy"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// Unbounded work is refused with the limit (also engine/src/limits.rs
//     `sizes_are_checked_without_overflow`, engine/src/sync.rs
//     `rasterising_a_box_far_beyond_the_map_costs_no_work`).

#[test]
fn every_size_count_and_rate_has_a_limit() {
    let quick = s(&repo_root().join("scenes/quickstart.ron"));
    let e = run_with_args(["panofleet", "run", &quick, "--threads", "100000"]).unwrap_err();
    assert!(e.to_string().contains("use 1 to 256"), "{e}");
    let e = run_with_args(["panofleet", "run", &quick, "--max-steps", "4000000000"]).unwrap_err();
    assert!(e.to_string().contains("limit of 1000000 ticks"), "{e}");
    let cases = [
        (
            scene_text(ROOM, "Random(2)", "    physics: (substeps: 4000000000),"),
            "limit of 1024",
        ),
        (
            scene_text(
                ROOM,
                "Random(2)",
                "    obstacles: [Box(min: (-100000.0, -100000.0), max: (100000.0, 100000.0), height: 1.0)],",
            ),
            "beyond the map",
        ),
        (
            scene_text(
                ROOM,
                "Random(2)",
                "    cameras: [(mount: Agent(0), every: Hz(1000000), kind: Erp(width: 64, height: 32, views: None))],",
            ),
            "limit of 1000 frames a second",
        ),
        (
            scene_text(
                ROOM,
                "Random(2)",
                "    max_steps: 100000,\n    cameras: [(mount: Agent(0), every: Ticks(1), kind: Erp(width: 64, height: 32, views: None))],",
            ),
            "limit of 100000 a camera",
        ),
        (
            scene_text(
                "Random(height: 5000, width: 5000, density: 0.3)",
                "Random(4)",
                "",
            ),
            "PANOFLEET_MAX_MAP_CELLS",
        ),
        (
            scene_text(
                "Random(height: 1000, width: 1000, density: 0.0)",
                "Random(300)",
                "",
            ),
            "PANOFLEET_MAX_DISTANCE_ENTRIES",
        ),
    ];
    for (text, expected) in cases {
        let e = load_err(&text);
        assert!(
            e.starts_with("hostile.ron:") && e.contains(expected),
            "{expected}: {e}"
        );
    }
    let dir = out_dir("limits");
    let mut args = bench_args(&dir.join("out"), &[]);
    let at = args.iter().position(|a| a == "--instances").unwrap();
    args[at + 1] = "1000000000".into();
    let e = run_with_args(args).unwrap_err().to_string();
    assert!(e.contains("limit of 10000000 instances"), "{e}");
    let mut args = bench_args(&dir.join("out"), &[]);
    let at = args.iter().position(|a| a == "--jobs").unwrap();
    args[at + 1] = "100000".into();
    let e = run_with_args(args).unwrap_err();
    assert!(e.to_string().contains("--jobs 100000"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_studys_depth_sources_and_draws_are_checked_before_anything_runs() {
    let study = s(&repo_root().join("scenes/recon-study-room.ron"));
    let dir = out_dir("study-args");
    let out = s(&dir.join("study"));
    for (extra, expected) in [
        (
            vec!["--depths", "ground-truth,lidar"],
            "--depths lidar: unknown depth source; use one of ground-truth, kinect-v1, stereo",
        ),
        (
            vec!["--stereo-draws", "0"],
            "--stereo-draws 0: use 1 to 100",
        ),
        (
            vec!["--images", "erp,fisheye"],
            "--images fisheye: unknown way of fusing; use one of erp, four-views, phone, operator, six-faces",
        ),
        (vec!["--draws", "101"], "--draws 101: use 1 to 100"),
    ] {
        let mut args = vec!["panofleet", "recon-study", &study, "--out", &out];
        args.extend(extra);
        let e = run_with_args(args).unwrap_err().to_string();
        assert!(e.contains(expected), "{expected}: {e}");
    }
    assert!(!dir.join("study").exists(), "nothing was written");
    std::fs::remove_dir_all(&dir).unwrap();
}

// A killed run's temporary files are removed by the next run of the folder (also
//     engine/src/io.rs `taking_the_lock_removes_a_killed_runs_temporary_files`).

#[test]
fn leftover_temporary_files_are_cleaned_up_on_the_next_run() {
    let dir = out_dir("leftovers");
    let out = dir.join("out");
    run_with_args(bench_args(&out, &[])).unwrap();
    let leftover = out.join(".episodes.jsonl.999999999.tmp");
    std::fs::write(&leftover, "half a file").unwrap();
    run_with_args(bench_args(&out, &[])).unwrap();
    assert!(!leftover.exists());
    let scene = capture_scene(&dir);
    let cap = dir.join("cap");
    let capture = |extra: &[&str]| {
        let mut args = vec![
            "panofleet".to_string(),
            "capture".into(),
            s(&scene),
            "--quiet".into(),
            "--gt-density".into(),
            "0".into(),
            "--out".into(),
            s(&cap),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        run_with_args(args).unwrap();
    };
    capture(&[]);
    let nested = cap.join("theta/erp/color/.00000001.jpg.999999999.tmp");
    std::fs::write(&nested, "half a frame").unwrap();
    capture(&["--resume"]);
    assert!(!nested.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
