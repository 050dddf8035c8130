"""panofleet from Python: deterministic fleets of robots that plan paths together and map
rooms with 360° cameras.

- ``ParallelEnv`` (PettingZoo), ``FleetGymEnv`` (Gymnasium), ``VectorEnv`` (N worlds stepped
  in Rust): the engine's grid world with actions from Python.
- ``World``: any scene run by its own policy (PIBT, LaCAM, DCC with its shield, ...), with the
  trajectory, the summary, captured frames and fused meshes as NumPy arrays.
- ``load_scene``, ``evaluate_mesh``, ``evaluate_trajectory`` (ATE and RPE, as evo),
  ``GridConfig`` (POGEMA's keywords), ``pogema_v0``.
- ``bench`` (a benchmark sweep and its records), ``fuse_folder`` (a capture folder fused
  into a mesh, depth from colour included).

Errors in scenes raise ``SceneError`` (a ValueError) naming the file, line:column, the field
and the fix.
"""

import json as _json

from . import _native
from ._native import SceneError, __version__
from .config import GridConfig
from .lab import bench, fuse_folder
from .world import Mesh, Trajectory, World, evaluate_mesh, evaluate_trajectory

__all__ = [
    "SceneError", "GridConfig", "ParallelEnv", "FleetGymEnv", "VectorEnv", "World", "Mesh",
    "Trajectory", "load_scene", "evaluate_mesh", "evaluate_trajectory", "bench", "fuse_folder", "pogema_v0", "__version__",
]


def load_scene(path=None, *, text=None) -> dict:
    """Checks a scene (file or RON text) and describes it: name, seed, map (rows), size,
    starts, goals, fov, policy, max_steps, and which plugin sections it has."""
    return _json.loads(_native.load_scene(None if path is None else str(path), text))


def __getattr__(name):
    # The environments import gymnasium and pettingzoo: loaded on first use, so that
    # `import panofleet` stays quick.
    if name in ("ParallelEnv", "FleetGymEnv"):
        from . import env

        return getattr(env, name)
    if name == "VectorEnv":
        from .vector import VectorEnv

        return VectorEnv
    if name in ("pogema_v0", "PogemaEnv"):
        from . import pogema

        return getattr(pogema, name)
    raise AttributeError(f"module 'panofleet' has no attribute {name!r}")
