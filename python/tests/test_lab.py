"""Benchmark sweeps and capture folders from Python."""

import subprocess

import pytest

import panofleet


def test_a_bench_sweep_writes_its_records_and_resumes(tmp_path):
    out = tmp_path / "sweep"
    kw = dict(suite="random", sizes=[16], density=0.2, agents=[4, 8], instances=[0, 1, 2],
              policies=["Pibt()", "Greedy()"], fovs=[9], max_steps=64)
    r = panofleet.bench(out, **kw)
    assert r["planned"] == 12 and r["ran"] == 12 and r["validation_failures"] == 0
    assert len(r["episodes"]) == 12
    rows = {(row["policy"], row["agents"]) for row in r["summary"]}
    assert len(rows) == 4 and len(r["summary"]) == 4
    again = panofleet.bench(out, **kw)
    assert again["ran"] == 0 and again["skipped"] == 12
    with pytest.raises(ValueError, match="other settings"):
        panofleet.bench(out, **{**kw, "density": 0.3})
    with pytest.raises(ValueError, match="suite"):
        panofleet.bench(tmp_path / "x", suite="nope")
    with pytest.raises(ValueError, match="does not apply to the random suite"):
        panofleet.bench(tmp_path / "y", suite="random", sets=["mazes"])


def test_a_bench_output_that_is_an_input_is_refused_and_the_input_kept(root, tmp_path):
    src = root / "tests/data/movingai/warehouse-10-20-10-2-1.map"
    map_file = tmp_path / "warehouse-10-20-10-2-1.map"
    map_file.write_bytes(src.read_bytes())
    with pytest.raises(ValueError, match="map"):
        panofleet.bench(map_file, suite="movingai", maps=[str(map_file)], agents=[2], instances=[0])
    assert map_file.read_bytes() == src.read_bytes()


def test_a_captured_folder_fuses_into_a_mesh(tmp_path, cli, room):
    if cli is None:
        pytest.skip("no panofleet program built to capture with: set PANOFLEET_CLI")
    scene = tmp_path / "room.ron"
    scene.write_text(room)
    subprocess.run([str(cli), "capture", str(scene), "--out", str(tmp_path / "cap"), "--write", "erp"],
                   check=True, capture_output=True)
    report, mesh = panofleet.fuse_folder(tmp_path / "cap", "(volume: (voxel_size: 0.05))")
    assert report["frames"] >= 5 and len(mesh) > 100
    truth = panofleet.World(text=room).ground_truth_mesh()
    assert panofleet.evaluate_mesh(mesh, truth)["precision"] > 0.8
    with pytest.raises(ValueError, match="fuse options"):
        panofleet.fuse_folder(tmp_path / "cap", "(voxel: 3)")
