"""Shared fixtures: the repository root (scenes/ and the CLI live there)."""

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


# A 5 × 7 room with a table, one robot with a small ERP camera and a TSDF map.
ROOM = """Scene(
    name: "python-room", seed: 1,
    map: Ascii(["@@@@@@@", "@.....@", "@.....@", "@.....@", "@@@@@@@"]),
    cell_size: 0.5, room_height: 2.5,
    obstacles: [Box(min: (1.2, 0.9), max: (1.8, 1.4), height: 0.8, material: Wood)],
    agents: Explicit([(start: (1, 1), goal: (3, 5))]),
    fov: 3, policy: Pibt(), max_steps: 12,
    cameras: [(name: "eye", mount: EveryAgent, height: 1.0, every: Ticks(1),
               kind: Erp(width: 128, height: 64, views: None))],
    mapping: (voxel: 0.05),
)"""


@pytest.fixture
def room() -> str:
    return ROOM


@pytest.fixture
def root() -> pathlib.Path:
    return ROOT


@pytest.fixture
def cli():
    """The `panofleet` program to compare against (None when there is none)."""
    return cli_path()


def cli_path():
    """The `panofleet` program to compare against: $PANOFLEET_CLI, else a built one in target/."""
    given = os.environ.get("PANOFLEET_CLI")
    if given:
        return pathlib.Path(given)
    for p in ("target/release/panofleet", "target/debug/panofleet", "target/debug/panofleet-cli"):
        if (ROOT / p).is_file():
            return ROOT / p
    return None
