//! `panofleet eval-traj` against evo on the same files (tests/data/trajectory: the study
//! loop's true trajectory and a drifted, scaled, jittered estimate of it, with evo 1.38.1's
//! figures), and its errors for bad input.

use std::path::PathBuf;

use panofleet_cli::run_with_args_to;
use panofleet_tests::repo_root;

fn data(name: &str) -> PathBuf {
    repo_root().join("tests/data/trajectory").join(name)
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("panofleet-traj-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn eval_traj(args: &[&str]) -> Result<String, String> {
    let mut out = Vec::new();
    let mut all = vec!["panofleet", "eval-traj"];
    all.extend(args);
    run_with_args_to(all, &mut out).map_err(|e| e.to_string())?;
    Ok(String::from_utf8(out).unwrap())
}

#[test]
fn ate_and_rpe_match_evo_on_the_same_trajectories() {
    let dir = scratch("evo");
    let json = dir.join("scores.json");
    let (est, gt) = (
        data("study-loop-estimated.tum"),
        data("study-loop-true.tum"),
    );
    let table = eval_traj(&[
        est.to_str().unwrap(),
        gt.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ])
    .unwrap();
    assert!(
        table.contains("**ATE RMSE 0.0302 m = 0.311 % of the path**"),
        "{table}"
    );
    let ours: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let evo: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("evo-reference.json")).unwrap())
            .unwrap();
    assert_eq!(ours["pairs"], evo["pairs"]);
    assert_eq!(ours["rpe_pairs"], evo["rpe_pairs"]);
    for part in ["ate", "rpe_translation", "rpe_rotation_deg"] {
        for stat in ["rmse", "mean", "median", "std", "min", "max"] {
            let (a, b) = (
                ours[part][stat].as_f64().unwrap(),
                evo[part][stat].as_f64().unwrap(),
            );
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-3),
                "{part}.{stat}: ours {a}, evo {b}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_trajectories_and_options_are_refused_with_the_file_and_line() {
    let dir = scratch("bad");
    let gt = data("study-loop-true.tum");
    let gt = gt.to_str().unwrap();
    let broken = dir.join("broken.tum");
    std::fs::write(&broken, "# a comment\n0.0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 1\n").unwrap();
    let e = eval_traj(&[broken.to_str().unwrap(), gt]).unwrap_err();
    assert!(
        e.contains("broken.tum") && e.contains("line 3") && e.contains("(8)"),
        "{e}"
    );
    let shifted = dir.join("late.tum");
    let late: String = std::fs::read_to_string(data("study-loop-true.tum"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let (t, rest) = l.split_once(' ').unwrap();
            format!("{} {rest}\n", t.parse::<f64>().unwrap() + 500.0)
        })
        .collect();
    std::fs::write(&shifted, late).unwrap();
    let e = eval_traj(&[shifted.to_str().unwrap(), gt]).unwrap_err();
    assert!(
        e.contains("0 poses associate") && e.contains("--max-time-diff"),
        "{e}"
    );
    let e = eval_traj(&[gt, gt, "--delta=-1"]).unwrap_err();
    assert!(e.contains("stretch -1 m"), "{e}");
    let missing = dir.join("none.tum");
    let e = eval_traj(&[missing.to_str().unwrap(), gt]).unwrap_err();
    assert!(e.contains("none.tum"), "{e}");
    // The JSON may not overwrite an input.
    let e = eval_traj(&[gt, gt, "--json", gt]).unwrap_err();
    assert!(e.contains("study-loop-true.tum"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
