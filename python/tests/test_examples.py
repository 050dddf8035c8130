"""The examples in python/examples run (small settings; Rerun saving to a file)."""

import importlib.util
import subprocess
import sys

import pytest


def run(root, tmp_path, name, *args):
    done = subprocess.run([sys.executable, str(root / "python/examples" / name), *args],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_random_episode(root, tmp_path):
    out = run(root, tmp_path, "random_episode.py", "--agents", "16", "--size", "20", "--steps", "64")
    assert "16 agents, 64 steps" in out


def test_training_skeleton_learns_to_avoid_collisions(root, tmp_path):
    out = run(root, tmp_path, "train_vector.py", "--iterations", "25")
    rewards = [float(line.split("reward ")[1].split(",")[0]) for line in out.splitlines()
               if line.startswith("iteration")]
    assert len(rewards) == 25
    assert sum(rewards[-5:]) / 5 > sum(rewards[:3]) / 3 + 0.3


@pytest.mark.skipif(importlib.util.find_spec("rerun") is None, reason="rerun-sdk is not installed")
def test_rerun_log_saves_a_recording(root, tmp_path):
    out = run(root, tmp_path, "rerun_log.py", "--ticks", "12", "--save", str(tmp_path / "run.rrd"))
    assert "12 ticks logged" in out
    assert (tmp_path / "run.rrd").stat().st_size > 10_000


@pytest.mark.skipif(importlib.util.find_spec("trimesh") is None, reason="trimesh is not installed")
def test_mesh_view_writes_a_ply_and_scores_it(root, tmp_path):
    out = run(root, tmp_path, "mesh_view.py", "--ticks", "12", "--out", str(tmp_path / "map.ply"))
    assert "F-score" in out
    assert (tmp_path / "map.ply").read_bytes().startswith(b"ply")


def test_the_readme_python_example_runs(root, tmp_path):
    text = (root / "README.md").read_text()
    start = text.index("```python\nimport numpy as np\nimport panofleet")
    code = text[start + len("```python\n"):text.index("```", start + 10)]
    script = tmp_path / "readme_example.py"
    script.write_text(code)
    done = subprocess.run([sys.executable, str(script)], cwd=root, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert "'agents': 64" in done.stdout and "(30, 8, 2)" in done.stdout
