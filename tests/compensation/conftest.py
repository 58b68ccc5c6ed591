"""Fixtures of the compensation tests: hu40t with the first error set of Table 3-2."""

from __future__ import annotations

import pytest
from compensation_helpers import MACHINES

from machtool.errors.io import load_error_file
from machtool.machine import Machine


@pytest.fixture(scope="session")
def hu40t_first() -> Machine:
    """hu40t with the first error set of Table 3-2 (the bundled default)."""
    return Machine.from_file("hu40t", load_error_file(MACHINES / "hu40t" / "errors-first.yaml"))
