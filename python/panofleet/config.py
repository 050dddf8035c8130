"""Scenes from keyword arguments: `GridConfig` mirrors POGEMA's GridConfig, so a POGEMA script
changes its import line and keeps its arguments."""

from __future__ import annotations

import dataclasses
from typing import Any, Optional, Sequence

import numpy as np

ON_TARGET = ("nothing", "restart")
"""What an agent does on its goal: "nothing" (it stays and may move on; the episode ends when
every agent stands on its goal at once, the engine's one-shot rule) or "restart" (it gets a new
goal: lifelong MAPF, the episode runs its whole budget). POGEMA's default "finish" (an agent
that arrives leaves the grid) is not a rule of this engine."""


@dataclasses.dataclass
class GridConfig:
    """A grid world as POGEMA describes one.

    size, density: a random square map (the DCC generator: each cell blocked with probability
    `density`, agents placed in one component); or `map`: rows as one string ('.' free, '#' or
    '@' blocked, one row a line), a list of row strings, or a 2-D array (nonzero blocked).
    agents_xy / targets_xy: explicit (row, col) starts and goals (POGEMA's x is the row).
    obs_radius r: the observation window is (2r + 1) × (2r + 1).
    """

    num_agents: int = 1
    size: int = 8
    density: float = 0.3
    obs_radius: int = 5
    max_episode_steps: int = 64
    seed: Optional[int] = None
    map: Any = None
    agents_xy: Optional[Sequence[Sequence[int]]] = None
    targets_xy: Optional[Sequence[Sequence[int]]] = None
    on_target: str = "nothing"
    collision_system: Optional[str] = None
    observation_type: str = "default"
    integration: Optional[str] = None
    name: str = "python"

    def __post_init__(self) -> None:
        if self.on_target not in ON_TARGET:
            raise ValueError(
                f"on_target={self.on_target!r}: panofleet supports {ON_TARGET}; POGEMA's "
                "'finish' (agents leave the grid on arrival) is not one of the engine's rules"
            )
        if self.collision_system not in (None, "dcc"):
            raise ValueError(
                f"collision_system={self.collision_system!r}: the engine has one rule set, the "
                "DCC environment's (swaps and moves into held cells revert, the lowest index wins "
                "a contested cell, following and rotations allowed; docs/architecture.md); leave "
                "it unset"
            )
        for field in ("num_agents", "size", "obs_radius", "max_episode_steps"):
            value = getattr(self, field)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{field}={value!r}: give a whole number of at least 1")
        if not 0.0 <= float(self.density) < 1.0:
            raise ValueError(f"density={self.density!r}: give a share in [0, 1)")
        if (self.agents_xy is None) != (self.targets_xy is None):
            raise ValueError("give agents_xy and targets_xy together (one (row, col) each per agent)")

    @property
    def lifelong(self) -> bool:
        return self.on_target == "restart"

    def map_rows(self) -> Optional[list]:
        """The map as row strings, or None for a random map."""
        m = self.map
        if m is None:
            return None
        if isinstance(m, str):
            rows = [r.strip() for r in m.strip().splitlines() if r.strip()]
        elif isinstance(m, np.ndarray) or (
            isinstance(m, (list, tuple)) and m and not isinstance(m[0], str)
        ):
            a = np.asarray(m)
            if a.ndim != 2:
                raise ValueError(f"map: a 2-D array of cells, got shape {a.shape}")
            rows = ["".join("@" if v else "." for v in row) for row in a]
        else:
            rows = [str(r) for r in m]
        if not rows:
            raise ValueError("map: no rows")
        return ["".join("@" if ch == "#" else ch for ch in r) for r in rows]

    def to_scene(self) -> str:
        """The scene file text (RON) of this configuration."""
        rows = self.map_rows()
        if rows is None:
            map_spec = f"Random(height: {int(self.size)}, width: {int(self.size)}, density: {float(self.density)!r})"
        else:
            map_spec = "Ascii([" + ", ".join(_ron_string(r) for r in rows) + "])"
        if self.agents_xy is not None:
            starts = [tuple(int(v) for v in p) for p in self.agents_xy]
            goals = [tuple(int(v) for v in p) for p in self.targets_xy]
            if len(starts) != len(goals):
                raise ValueError(
                    f"{len(starts)} agents_xy and {len(goals)} targets_xy: give one target per agent"
                )
            agents = "Explicit([" + ", ".join(
                f"(start: ({s[0]}, {s[1]}), goal: ({g[0]}, {g[1]}))" for s, g in zip(starts, goals)
            ) + "])"
        else:
            agents = f"Random({int(self.num_agents)})"
        height = int(self.size) if rows is None else len(rows)
        width = int(self.size) if rows is None else max(len(r) for r in rows)
        side = 2 * int(self.obs_radius) + 1
        if side >= min(height, width):
            largest = (min(height, width) - 2) // 2
            fix = f"use obs_radius <= {largest} or a larger map" if largest >= 1 else "use a larger map"
            raise ValueError(
                f"obs_radius={self.obs_radius}: the {side} × {side} window must be smaller than the "
                f"{height} × {width} map; {fix}"
            )
        seed = 0 if self.seed is None else int(self.seed)
        return (
            f"Scene(name: {_ron_string(self.name)}, seed: {seed}, map: {map_spec}, agents: {agents}, "
            f"fov: {2 * int(self.obs_radius) + 1}, policy: Random(), "
            f"max_steps: {int(self.max_episode_steps)}, physics: (enabled: false))"
        )


def _ron_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
