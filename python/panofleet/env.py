"""PettingZoo and Gymnasium environments over the engine's grid world.

`ParallelEnv` is PettingZoo's parallel API (every agent acts each step); `FleetGymEnv` is the
whole fleet as one Gymnasium agent (a MultiDiscrete action, the stacked observations).
Both step one world in Rust: the grid rules, rewards and observations are the engine's
(docs/dcc.md), the same as `panofleet run` plays.
"""

from __future__ import annotations

import functools
import json
from typing import Any, Dict, Optional

import numpy as np

from . import _native
from .config import GridConfig

try:  # The base class only adds PettingZoo's defaults; the API is implemented here.
    from pettingzoo import ParallelEnv as _ParallelBase
except ImportError:  # pragma: no cover - pettingzoo is an optional dependency
    _ParallelBase = object

import gymnasium
from gymnasium import spaces

def scene_arguments(scene=None, text=None, grid_config=None, **grid) -> Dict[str, Any]:
    """Where a world comes from: a scene file, scene text, a GridConfig, or GridConfig's
    keyword arguments (POGEMA's names)."""
    given = sum(x is not None for x in (scene, text, grid_config)) + (1 if grid else 0)
    if given > 1:
        raise ValueError("give one of: a scene file, text=..., grid_config=..., or GridConfig keywords")
    if scene is not None:
        return {"path": str(scene), "text": None, "lifelong": False}
    if text is not None:
        return {"path": None, "text": text, "lifelong": False}
    config = grid_config if grid_config is not None else GridConfig(**grid)
    return {"path": None, "text": config.to_scene(), "lifelong": config.lifelong}


class _Arrays:
    """NumPy views of one GridEnv's buffers."""

    def __init__(self, core: "_native.GridEnv"):
        self.core = core
        self.n = core.num_agents
        l = core.side
        if core.observation == "dcc":
            self.obs_shape, self.obs_dtype = (6, l, l), np.uint8
        else:
            self.obs_shape, self.obs_dtype = (3, l, l), np.float32

    def observations(self) -> np.ndarray:
        return np.frombuffer(self.core.observations(), dtype=self.obs_dtype).reshape(
            (self.n,) + self.obs_shape
        )

    def rewards(self) -> np.ndarray:
        return np.frombuffer(self.core.rewards(), dtype=np.float32)

    def flags(self, name: str) -> np.ndarray:
        return np.frombuffer(getattr(self.core, name)(), dtype=np.uint8).astype(bool)

    def cells(self, name: str) -> np.ndarray:
        return np.frombuffer(getattr(self.core, name)(), dtype=np.int32).reshape(self.n, 2)


def _state_array(core) -> np.ndarray:
    h, w, blocked, agents, goals = core.state()
    out = np.zeros((3, h, w), dtype=np.uint8)
    out[0] = np.frombuffer(blocked, dtype=np.uint8).reshape(h, w)
    out[1] = np.frombuffer(agents, dtype=np.uint32).reshape(h, w) > 0
    out[2] = np.minimum(np.frombuffer(goals, dtype=np.uint32).reshape(h, w), 255)
    return out


class ParallelEnv(_ParallelBase):
    """PettingZoo ParallelEnv of a panofleet scene.

    ParallelEnv("scenes/quickstart.ron"), ParallelEnv(text="Scene(...)"), or with POGEMA's
    GridConfig keywords: ParallelEnv(num_agents=64, size=40, density=0.3, obs_radius=4,
    max_episode_steps=256, seed=1). observation="dcc" gives the 6 DCC planes as uint8,
    "pogema" POGEMA's 3 planes as float32. on_target="restart" (a GridConfig keyword) or
    lifelong=True hands out a new goal on arrival.
    """

    metadata = {"name": "panofleet_v0", "render_modes": ["rgb_array", "ansi"], "is_parallelizable": True}

    def __init__(
        self,
        scene=None,
        *,
        text: Optional[str] = None,
        grid_config: Optional[GridConfig] = None,
        observation: str = "dcc",
        lifelong: Optional[bool] = None,
        threads: int = 1,
        render_mode: Optional[str] = None,
        **grid,
    ):
        where = scene_arguments(scene, text, grid_config, **grid)
        if lifelong is None:
            lifelong = where["lifelong"]
        if render_mode not in (None, "rgb_array", "ansi"):
            raise ValueError(f"render_mode={render_mode!r}: use 'rgb_array', 'ansi' or None")
        self.render_mode = render_mode
        self._core = _native.GridEnv(
            path=where["path"], text=where["text"], observation=observation,
            lifelong=bool(lifelong), threads=threads,
        )
        self._arrays = _Arrays(self._core)
        n = self._core.num_agents
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agent_name_mapping = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents = list(self.possible_agents)
        self._obs_space = spaces.Box(
            0, 1, shape=self._arrays.obs_shape, dtype=self._arrays.obs_dtype
        )
        self._act_space = spaces.Discrete(5)
        h, w, *_ = self._core.state()
        self.state_space = spaces.Box(0, 255, shape=(3, h, w), dtype=np.uint8)
        self._needs_reset = True

    # PettingZoo asks for the same space object every time.
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    @property
    def num_agents(self) -> int:
        return len(self.agents)

    @property
    def max_num_agents(self) -> int:
        return len(self.possible_agents)

    # The episode bookkeeping the Gymnasium and POGEMA views share.
    def _restart(self, seed: Optional[int]) -> None:
        self._core.reset(seed)
        self.agents = list(self.possible_agents)
        self._needs_reset = False

    def _ended(self) -> bool:
        """After a step: whether the episode ended (the agents are then gone)."""
        if self._core.terminated or self._core.truncated:
            self.agents = []
            self._needs_reset = True
            return True
        return False

    def _play(self, joint: bytes) -> None:
        """One step of the whole fleet from action bytes (the engine's order)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step(): the episode is over")
        self._core.step(joint)
        self._ended()

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        self._restart(seed)
        obs = self._arrays.observations()
        on_goal = self._arrays.flags("on_goal")
        infos = {a: {"on_goal": bool(on_goal[i]), "collided": False, "reached": 0}
                 for i, a in enumerate(self.agents)}
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def step(self, actions: Dict[str, int]):
        if self._needs_reset or not self.agents:
            raise RuntimeError("call reset() before step(): the episode is over")
        # The action dict is read, the world stepped and the per-agent dicts built in Rust.
        rewards, terminations, truncations, infos = self._core.step_agents(actions)
        observations = dict(zip(self.agents, self._arrays.observations()))
        self._ended()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The whole grid: blocked cells, agents, goals (3 × height × width, uint8)."""
        return _state_array(self._core)

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode: pass render_mode='rgb_array' or 'ansi'")
            return None
        if self.render_mode == "ansi":
            return _ansi(self._core)
        h, w, rgb = self._core.render_rgb()
        return np.frombuffer(rgb, dtype=np.uint8).reshape(h, w, 3)

    def close(self):
        pass

    # Beyond PettingZoo.
    def positions(self) -> np.ndarray:
        """(row, col) of every agent, (agents, 2) int32."""
        return self._arrays.cells("positions")

    def goals(self) -> np.ndarray:
        """(row, col) of every goal, (agents, 2) int32."""
        return self._arrays.cells("goals")

    def summary(self) -> dict:
        """The episode's metrics (the fields of `panofleet run --json`)."""
        return json.loads(self._core.summary())

    def world_hash(self) -> int:
        """64-bit hash of the world: equal after equal steps, bit for bit."""
        return self._core.world_hash()


def _ansi(core) -> str:
    rows = [list(r) for r in core.map_rows()]
    n = core.num_agents
    goals = np.frombuffer(core.goals(), dtype=np.int32).reshape(n, 2)
    pos = np.frombuffer(core.positions(), dtype=np.int32).reshape(n, 2)
    for r, c in goals:
        rows[r][c] = "g"
    for i, (r, c) in enumerate(pos):
        rows[r][c] = "A" if (goals[i] == (r, c)).all() else "a"
    return "\n".join("".join(r) for r in rows)


class FleetGymEnv(gymnasium.Env):
    """The whole fleet as one Gymnasium agent: observation (agents, planes, l, l), action
    MultiDiscrete([5] × agents), reward the sum of the agents' rewards; terminated when every
    agent stands on its goal at once, truncated at the tick budget."""

    metadata = {"render_modes": ["rgb_array", "ansi"]}

    def __init__(self, scene=None, *, text=None, grid_config=None, observation="dcc",
                 lifelong=None, threads=1, render_mode=None, **grid):
        self._env = ParallelEnv(scene, text=text, grid_config=grid_config, observation=observation,
                                lifelong=lifelong, threads=threads, render_mode=render_mode, **grid)
        self.render_mode = render_mode
        core = self._env._core
        n = core.num_agents
        self.observation_space = spaces.Box(
            0, 1, shape=(n,) + self._env._arrays.obs_shape, dtype=self._env._arrays.obs_dtype
        )
        self.action_space = spaces.MultiDiscrete([5] * n)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        self._env._restart(seed)
        return self._env._arrays.observations().copy(), self._info()

    def _info(self) -> dict:
        a = self._env._arrays
        return {"on_goal": a.flags("on_goal"), "collided": a.flags("collided")}

    def step(self, action):
        self._env._play(np.asarray(action, dtype=np.uint8).reshape(-1).tobytes())
        a, core = self._env._arrays, self._env._core
        return (a.observations().copy(), float(a.rewards().sum()), core.terminated, core.truncated,
                self._info())

    def render(self):
        return self._env.render()
