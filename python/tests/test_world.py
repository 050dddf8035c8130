"""Scenes run by their own policies from Python: the same trajectory as `panofleet run`,
frames and meshes as arrays, mesh scores, scene checks."""

import json
import subprocess

import numpy as np
import pytest

import panofleet

def test_a_scene_runs_to_the_same_trajectory_as_the_cli(root, tmp_path, cli):
    if cli is None:
        pytest.skip("no panofleet program built: set PANOFLEET_CLI or build target/release/panofleet")
    scene = root / "scenes/quickstart.ron"
    record = tmp_path / "run.jsonl"
    subprocess.run([str(cli), "run", str(scene), "--record", str(record)], check=True,
                   capture_output=True)
    lines = [json.loads(l) for l in record.read_text().splitlines()]
    steps = lines[1:]
    world = panofleet.World(scene)
    world.run()
    t = world.trajectory()
    assert t.positions.shape == (len(steps), 8, 2)
    assert t.positions.tolist() == [s["positions"] for s in steps]
    assert t.actions.tolist() == [s["actions"] for s in steps]
    assert np.array_equal(t.rewards, np.array([s["rewards"] for s in steps], dtype=np.float32))
    summary = world.summary()
    assert summary["solved"] and summary["steps"] == len(steps)
    assert np.array_equal(world.poses(), t.poses[-1])


def test_the_environment_replays_a_policy_run_exactly(root):
    # The external actions path is the engine's: PIBT's actions replayed through ParallelEnv
    # land every agent where PIBT's own run did.
    scene = root / "scenes/quickstart.ron"
    world = panofleet.World(scene)
    world.run()
    t = world.trajectory()
    env = panofleet.ParallelEnv(scene)
    env.reset(seed=7)
    for k in range(len(t.actions)):
        env.step({f"agent_{i}": int(a) for i, a in enumerate(t.actions[k])})
        assert env.positions().tolist() == t.positions[k].tolist()


def test_policies_can_be_swapped_and_runs_are_deterministic(root):
    scene = root / "scenes/quickstart.ron"
    a = panofleet.World(scene, policy="Lacam()")
    a.run()
    b = panofleet.World(scene, policy="Lacam()")
    b.run()
    assert a.policy == "Lacam" and a.summary()["solved"]
    assert a.world_hash() == b.world_hash()


def test_frames_and_meshes_come_back_as_arrays(room):
    world = panofleet.World(text=room)
    world.tick()
    frames = world.frames()
    assert len(frames) == 1
    f = frames[0]
    assert f["kind"] == "erp" and f["rgb"].shape == (64, 128, 3) and f["depth"].shape == (64, 128)
    assert f["labels"].shape == (64, 128) and f["pose"].shape == (4, 4)
    # Depth is the range to the room's walls: between the nearest wall and the far corner.
    assert 0.2 < float(f["depth"].min()) and float(f["depth"].max()) < 4.0
    world.run()
    assert world.map_owners() == ["fleet"]
    mesh = world.mesh()
    assert len(mesh) > 100 and mesh.vertices.shape[1] == 3 and mesh.colours.shape == mesh.vertices.shape
    assert mesh.faces.max() < len(mesh.vertices)
    truth = world.ground_truth_mesh()
    scores = panofleet.evaluate_mesh(mesh, truth, threshold=0.05)
    assert 0.5 < scores["precision"] <= 1.0 and 0.0 < scores["recall"] <= 1.0
    same = panofleet.evaluate_mesh(truth, truth, threshold=0.05)
    assert same["fscore"] > 0.99


def test_load_scene_describes_and_checks(root):
    d = panofleet.load_scene(root / "scenes/quickstart.ron")
    assert d["name"] == "quickstart" and len(d["starts"]) == 8 and d["height"] == 10
    with pytest.raises(panofleet.SceneError, match=r"1:\d+: field `fov`"):
        panofleet.load_scene(text='Scene(map: Ascii([".."]), agents: Random(1), policy: Pibt(), fov: 3)')
    with pytest.raises(panofleet.SceneError, match="unknown policy `Nope`"):
        panofleet.World(text='Scene(map: Ascii(["....", "....", "....", "...."]), agents: Random(1), '
                             'policy: Nope(), fov: 3)')


def test_mesh_errors_are_exceptions(room):
    world = panofleet.World(text=room)
    with pytest.raises(ValueError, match="no map"):
        world.mesh("agent9")
    bad = panofleet.Mesh(np.zeros((3, 3), np.float32), np.array([[0, 1, 5]], np.uint32), np.zeros((3, 3), np.uint8))
    with pytest.raises(ValueError, match="face 0"):
        panofleet.evaluate_mesh(bad, bad)


def test_trajectories_are_scored_as_evo_scores_them(root):
    data = root / "tests" / "data" / "trajectory"
    evo = json.loads((data / "evo-reference.json").read_text())
    est, gt = data / "study-loop-estimated.tum", data / "study-loop-true.tum"
    from_files = panofleet.evaluate_trajectory(est, gt)
    # The same poses as arrays give the same scores.
    rows = lambda p: np.loadtxt(p, comments="#")
    from_arrays = panofleet.evaluate_trajectory(rows(est), rows(gt))
    assert from_arrays == from_files
    assert from_files["pairs"] == evo["pairs"] and from_files["rpe_pairs"] == evo["rpe_pairs"]
    for part in ("ate", "rpe_translation", "rpe_rotation_deg"):
        for stat in ("rmse", "mean", "median", "std", "min", "max"):
            assert from_files[part][stat] == pytest.approx(evo[part][stat], rel=1e-9, abs=1e-12)
    se3 = panofleet.evaluate_trajectory(est, gt, align="se3")
    assert se3["scale"] == 1.0 and se3["ate"]["rmse"] > from_files["ate"]["rmse"]
    with pytest.raises(ValueError, match="align"):
        panofleet.evaluate_trajectory(est, gt, align="affine")
    with pytest.raises(ValueError, match=r"\(N, 8\)"):
        panofleet.evaluate_trajectory(np.zeros((4, 7)), gt)
    bad = rows(gt)
    bad[2, 4:8] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(ValueError, match="row 2.*quaternion"):
        panofleet.evaluate_trajectory(bad, gt)
