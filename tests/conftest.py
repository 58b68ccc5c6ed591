"""Shared test fixtures: where the repository and its bundled machine files are."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
MACHINES = REPO_ROOT / "machines"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository checkout (the directory holding ``src/`` and ``machines/``)."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def machines_dir() -> Path:
    """The bundled machine files."""
    return MACHINES
