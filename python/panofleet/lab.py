"""The lab from Python: benchmark sweeps (the runner of `panofleet bench`) and capture folders
fused into meshes (the library call behind `panofleet fuse`)."""

from __future__ import annotations

import json
import pathlib
from typing import Optional, Sequence, Tuple

from . import _native
from .world import Mesh


def bench(out, suite: str = "random", policies: Sequence[str] = ("Pibt()",), fovs: Sequence[int] = (9,),
          agents: Optional[Sequence[int]] = None, instances: Optional[Sequence[int]] = None,
          sizes: Optional[Sequence[int]] = None, density: Optional[float] = None, data=None,
          sets: Optional[Sequence[str]] = None, maps: Sequence = (), scens: Sequence = (),
          max_steps: Optional[int] = None, physics: bool = False, seed: int = 0, jobs: int = 1,
          plots: bool = False) -> dict:
    """Runs a sweep (suites × agent counts × policies × FOVs × instances) into the folder `out`
    and returns its report with the summary rows and every episode's record (the lines of
    `out/episodes.jsonl`). A second call with the same settings runs only what is missing;
    other settings into the same folder are refused, and so is an `out` that is one of the
    suite's inputs. Suites: "random" (sizes, density 0.3 unless given),
    "dcc-testset" and "pogema" (read from `data`, the folder holding dcc-testset/ and
    pogema/), "movingai" (maps, scens). docs/benchmarking.md describes every field."""
    report = json.loads(_native.bench(
        str(out), suite=suite, policies=list(policies), fovs=[int(f) for f in fovs],
        agents=None if agents is None else [int(a) for a in agents],
        instances=None if instances is None else [int(i) for i in instances],
        sizes=None if sizes is None else [int(s) for s in sizes],
        density=None if density is None else float(density),
        data=None if data is None else str(data), sets=None if sets is None else list(sets),
        maps=[str(m) for m in maps], scens=[str(s) for s in scens], max_steps=max_steps,
        physics=physics, seed=int(seed), jobs=int(jobs), plots=plots,
    ))
    lines = (pathlib.Path(out) / "episodes.jsonl").read_text().splitlines()
    report["episodes"] = [json.loads(line) for line in lines if line.strip()]
    return report


def fuse_folder(folder, options: Optional[str] = None, min_weight: float = 0.0,
                threads: int = 1) -> Tuple[dict, Mesh]:
    """Fuses a capture folder into a TSDF map and returns (report, mesh). `options` is the RON
    of the fusion settings, as `panofleet fuse` takes them, e.g. "(depth: Stereo(), stride: 2,
    volume: (voxel_size: 0.04))" for depth from colour (docs/mapping.md)."""
    report, v, f, c = _native.fuse_folder(str(folder), options, float(min_weight), int(threads))
    return json.loads(report), Mesh._from((v, f, c))
