"""N worlds of one scene stepped together in Rust, for RL throughput: every array is stacked
(num_envs, agents, ...) and no Python object is made per agent."""

from __future__ import annotations

from typing import Optional

import numpy as np

from . import _native
from .env import scene_arguments


class VectorEnv:
    """N copies of one scene (world k seeded seed + k × 1 000 003, counting on at each
    reset), stepped in parallel on `threads` threads; results are the same for any thread
    count. A world whose episode ends is reset in the same step: the observation returned is
    the new episode's first, and ``infos["episode"]`` reports the finished one (ended,
    length, mean return, success rate per world).

    VectorEnv(8, num_agents=64, size=40, density=0.3, obs_radius=4) or
    VectorEnv(8, "scenes/quickstart.ron").
    """

    def __init__(self, num_envs: int, scene=None, *, text=None, grid_config=None,
                 observation: str = "dcc", lifelong: Optional[bool] = None, threads: int = 1,
                 seed: Optional[int] = None, **grid):
        where = scene_arguments(scene, text, grid_config, **grid)
        if lifelong is None:
            lifelong = where["lifelong"]
        self._core = _native.VectorEnv(
            int(num_envs), path=where["path"], text=where["text"], observation=observation,
            lifelong=bool(lifelong), threads=threads, seed=seed,
        )
        self.num_envs = self._core.num_envs
        self.num_agents = self._core.num_agents
        l = self._core.side
        if self._core.observation == "dcc":
            self.observation_shape, self.observation_dtype = (6, l, l), np.uint8
        else:
            self.observation_shape, self.observation_dtype = (3, l, l), np.float32
        try:
            from gymnasium import spaces

            self.single_observation_space = spaces.Box(
                0, 1, shape=(self.num_agents,) + self.observation_shape, dtype=self.observation_dtype)
            self.single_action_space = spaces.MultiDiscrete([5] * self.num_agents)
            self.action_space = spaces.MultiDiscrete(np.full((self.num_envs, self.num_agents), 5))
        except ImportError:  # pragma: no cover - spaces are a convenience
            pass

    def _observations(self) -> np.ndarray:
        return np.frombuffer(self._core.observations(), dtype=self.observation_dtype).reshape(
            (self.num_envs, self.num_agents) + self.observation_shape)

    def _grid(self, raw: bytes, dtype) -> np.ndarray:
        return np.frombuffer(raw, dtype=dtype).reshape(self.num_envs, self.num_agents)

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        self._core.reset(seed)
        return self._observations(), {"on_goal": self._grid(self._core.on_goal(), np.uint8).astype(bool)}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.uint8)
        if a.shape != (self.num_envs, self.num_agents):
            raise ValueError(f"actions of shape {a.shape}: give ({self.num_envs}, {self.num_agents})")
        self._core.step(a.tobytes())
        ended, term, trunc, length, ret, success = self._core.finished()
        ended_a = np.frombuffer(ended, dtype=np.uint8).astype(bool)
        term_a = np.frombuffer(term, dtype=np.uint8).astype(bool)
        trunc_a = np.frombuffer(trunc, dtype=np.uint8).astype(bool)
        terminations = np.repeat(term_a[:, None], self.num_agents, axis=1)
        truncations = np.repeat(trunc_a[:, None], self.num_agents, axis=1)
        infos = {
            "on_goal": self._grid(self._core.on_goal(), np.uint8).astype(bool),
            "collided": self._grid(self._core.collided(), np.uint8).astype(bool),
            "episode": {
                "ended": ended_a,
                "length": np.frombuffer(length, dtype=np.uint32),
                "mean_return": np.frombuffer(ret, dtype=np.float32),
                "success_rate": np.frombuffer(success, dtype=np.float32),
            },
        }
        return self._observations(), self._grid(self._core.rewards(), np.float32), terminations, truncations, infos

    def sample_actions(self, rng: Optional[np.random.Generator] = None) -> np.ndarray:
        rng = rng if rng is not None else np.random.default_rng()
        return rng.integers(0, 5, size=(self.num_envs, self.num_agents), dtype=np.uint8)

    def world_hash(self) -> int:
        return self._core.world_hash()

    def close(self):
        pass
