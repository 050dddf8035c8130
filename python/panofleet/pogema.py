"""POGEMA's own interface over the engine, so a POGEMA script changes its import and
constructor line only: ``pogema_v0(grid_config=GridConfig(...))`` returns a list-based
multi-agent env (or, with ``integration="PettingZoo"``, a `ParallelEnv`) with POGEMA's
observation (3 float32 planes: obstacles, agents, target) and its action order (0 stay, 1 up,
2 down, 3 left, 4 right). The grid rules and the map generator are the engine's, not
POGEMA's."""

from __future__ import annotations

from typing import Optional

import numpy as np

from .config import GridConfig
from .env import ParallelEnv

# POGEMA's action k as the engine's (0 up, 1 down, 2 left, 3 right, 4 stay).
POGEMA_TO_ENGINE = np.array([4, 0, 1, 2, 3], dtype=np.uint8)


class PogemaEnv:
    """POGEMA's list API: reset() -> (obs list, info list); step(actions) -> (obs, rewards,
    terminated, truncated, infos), each a list by agent."""

    def __init__(self, grid_config: GridConfig, threads: int = 1):
        self.grid_config = grid_config
        self._env = ParallelEnv(grid_config=grid_config, observation="pogema", threads=threads)
        self._rng = np.random.default_rng(grid_config.seed)
        from gymnasium import spaces

        l = 2 * grid_config.obs_radius + 1
        self.observation_space = spaces.Box(0.0, 1.0, shape=(3, l, l), dtype=np.float32)
        self.action_space = spaces.Discrete(5)

    def get_num_agents(self) -> int:
        return len(self._env.possible_agents)

    def sample_actions(self):
        return self._rng.integers(0, 5, size=self.get_num_agents()).tolist()

    def reset(self, seed: Optional[int] = None, **kwargs):
        if seed is None:
            seed = self.grid_config.seed
        self._env._restart(seed)
        obs = self._env._arrays.observations()
        return list(obs), [{} for _ in range(self.get_num_agents())]

    def step(self, actions):
        self._env._play(POGEMA_TO_ENGINE[np.asarray(actions, dtype=np.int64)].tobytes())
        a, core = self._env._arrays, self._env._core
        n = self.get_num_agents()
        term, trunc = core.terminated, core.truncated
        rewards = a.rewards()
        on_goal = a.flags("on_goal")
        infos = [{"on_goal": bool(on_goal[i])} for i in range(n)]
        return list(a.observations()), rewards.tolist(), [term] * n, [trunc] * n, infos

    def get_agents_xy(self):
        return self._env.positions().tolist()

    def get_targets_xy(self):
        return self._env.goals().tolist()

    def render(self):
        from .env import _ansi

        print(_ansi(self._env._core))

    def close(self):
        pass


def pogema_v0(grid_config: GridConfig = None, **kwargs):
    """POGEMA's constructor: a PogemaEnv, or a ParallelEnv when
    ``grid_config.integration == "PettingZoo"``."""
    config = grid_config if grid_config is not None else GridConfig(**kwargs)
    if config.integration in (None, "gymnasium", "Gymnasium"):
        return PogemaEnv(config)
    if config.integration == "PettingZoo":
        return ParallelEnv(grid_config=config, observation="pogema")
    raise ValueError(f"integration={config.integration!r}: use None or 'PettingZoo'")
