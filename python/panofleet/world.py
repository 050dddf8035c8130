"""Any scene run by its own policy, with the trajectory, the summary, the captured frames and
the fleet's meshes as NumPy arrays; meshes scored as `panofleet eval` scores them."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from . import _native


@dataclass
class Mesh:
    """A triangle mesh: vertices (V, 3) float32 metres, faces (F, 3) uint32, colours (V, 3)
    uint8 sRGB."""

    vertices: np.ndarray
    faces: np.ndarray
    colours: np.ndarray

    @classmethod
    def _from(cls, raw) -> "Mesh":
        v, f, c = raw
        return cls(
            np.frombuffer(v, dtype=np.float32).reshape(-1, 3),
            np.frombuffer(f, dtype=np.uint32).reshape(-1, 3),
            np.frombuffer(c, dtype=np.uint8).reshape(-1, 3),
        )

    def __len__(self) -> int:
        return len(self.faces)


@dataclass
class Trajectory:
    """Per tick (the state after tick t + 1): positions (T, n, 2) (row, col), actions (T, n)
    (0 up, 1 down, 2 left, 3 right, 4 stay), rewards (T, n), poses (T, n, 3) (x, y metres,
    heading radians)."""

    positions: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    poses: np.ndarray


def _image(d: dict) -> dict:
    if "rgb" not in d:
        return d
    h, w = d["height"], d["width"]
    d["rgb"] = np.frombuffer(d["rgb"], dtype=np.uint8).reshape(h, w, 3)
    d["depth"] = np.frombuffer(d["depth"], dtype=np.float32).reshape(h, w)
    d["labels"] = np.frombuffer(d["labels"], dtype=np.uint8).reshape(h, w)
    return d


class World:
    """A scene run by the policy it names (or `policy="Pibt(swap: true)"` in its place).

    world = World("scenes/quickstart.ron"); world.run(); world.summary(); world.trajectory().
    With cameras, `frames()` gives this tick's images (rgb, depth, labels, pose); with a
    `mapping` section, `mesh()` the fused TSDF map's mesh.
    """

    def __init__(self, scene=None, *, text: Optional[str] = None, policy: Optional[str] = None,
                 seed: Optional[int] = None, max_steps: Optional[int] = None, threads: int = 1):
        self._core = _native.World(path=None if scene is None else str(scene), text=text,
                                   policy=policy, seed=seed, max_steps=max_steps, threads=threads)

    def tick(self) -> bool:
        return self._core.tick()

    def run(self, ticks: Optional[int] = None) -> int:
        return self._core.run(ticks)

    @property
    def done(self) -> bool:
        return self._core.done

    @property
    def ticks(self) -> int:
        return self._core.tick_count

    @property
    def policy(self) -> str:
        return self._core.policy

    def positions(self) -> np.ndarray:
        return np.frombuffer(self._core.positions(), dtype=np.int32).reshape(-1, 2)

    def goals(self) -> np.ndarray:
        return np.frombuffer(self._core.goals(), dtype=np.int32).reshape(-1, 2)

    def poses(self) -> np.ndarray:
        """(x, y metres, heading radians) of every agent now, (agents, 3) float32."""
        return np.frombuffer(self._core.poses(), dtype=np.float32).reshape(-1, 3)

    def set_goal(self, agent: int, row: int, col: int) -> None:
        self._core.set_goal(int(agent), int(row), int(col))

    def summary(self) -> dict:
        return json.loads(self._core.summary())

    def trajectory(self) -> Trajectory:
        t, n, pos, act, rew, poses = self._core.trajectory()
        return Trajectory(
            np.frombuffer(pos, dtype=np.int32).reshape(t, n, 2),
            np.frombuffer(act, dtype=np.uint8).reshape(t, n),
            np.frombuffer(rew, dtype=np.float32).reshape(t, n),
            np.frombuffer(poses, dtype=np.float32).reshape(t, n, 3),
        )

    def frames(self) -> List[dict]:
        out = []
        for d in self._core.frames():
            d["pose"] = np.asarray(d["pose"], dtype=np.float64).reshape(4, 4)
            _image(d)
            for v in d["views"]:
                v["pose"] = np.asarray(v["pose"], dtype=np.float64).reshape(4, 4)
                _image(v)
            out.append(d)
        return out

    def map_owners(self) -> List[str]:
        return self._core.map_owners()

    def mesh(self, owner: Optional[str] = None, min_weight: float = 0.0) -> Mesh:
        return Mesh._from(self._core.mesh(owner, float(min_weight)))

    def ground_truth_mesh(self) -> Mesh:
        return Mesh._from(self._core.ground_truth_mesh())

    def world_hash(self) -> int:
        return self._core.world_hash()


def evaluate_mesh(predicted: Mesh, reference: Mesh, threshold: float = 0.05, seed: int = 0) -> dict:
    """Accuracy, completeness, precision, recall and F-score of `predicted` against
    `reference` at `threshold` metres (points sampled on both meshes, as `panofleet eval`)."""

    def parts(m: Mesh):
        return (np.ascontiguousarray(m.vertices, dtype=np.float32).tobytes(),
                np.ascontiguousarray(m.faces, dtype=np.uint32).tobytes(),
                np.ascontiguousarray(m.colours, dtype=np.uint8).tobytes() if m.colours is not None else b"")

    return json.loads(_native.evaluate_mesh(*parts(predicted), *parts(reference),
                                            threshold=float(threshold), seed=int(seed)))


def evaluate_trajectory(estimated, reference, align: str = "sim3", max_time_diff: float = 0.01,
                        delta: float = 1.0) -> dict:
    """An estimated camera trajectory scored against the true one, as ``panofleet eval-traj``
    (and evo) score it: poses associated by time within `max_time_diff` seconds, the estimate
    aligned by Umeyama (``"sim3"``, ``"se3"`` or ``"none"``), the ATE (``ate``: rmse, mean,
    median, std, min, max, metres; ``ate_rmse_percent_of_path``) and the RPE over `delta`
    metres (``rpe_translation`` metres, ``rpe_rotation_deg``). Each trajectory is a TUM file
    path or an (N, 8) array of ``t tx ty tz qx qy qz qw`` rows (camera to world)."""

    def part(t, what):
        if isinstance(t, (str, os.PathLike)):
            return os.fspath(t), None
        a = np.asarray(t, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 8:
            raise ValueError(f"the {what} must be a TUM file path or an (N, 8) array of "
                             f"t tx ty tz qx qy qz qw rows, not an array of shape {a.shape}")
        return None, np.ascontiguousarray(a, dtype="<f8").tobytes()

    est_path, est_rows = part(estimated, "estimated trajectory")
    ref_path, ref_rows = part(reference, "reference trajectory")
    return json.loads(_native.evaluate_trajectory(est_path, est_rows, ref_path, ref_rows,
                                                  align=str(align),
                                                  max_time_diff=float(max_time_diff),
                                                  delta=float(delta)))
