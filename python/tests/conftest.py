"""Shared fixtures: the repository root (scenes/ and the CLI live there)."""

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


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
