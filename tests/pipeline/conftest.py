"""Fixtures of the pipeline tests: machine sets of the bundled machines (session-wide)."""

from __future__ import annotations

import pytest

from machtool.ephemeral import MachineSet
from machtool.errors.errorset import ErrorSet

from ._helpers import CORPUS, bundled_errors, require


@pytest.fixture(scope="session")
def hu40t_set() -> MachineSet:
    """hu40t with its bundled first error set (errors-first.yaml)."""
    return MachineSet("hu40t", bundled_errors("hu40t"))


@pytest.fixture(scope="session")
def trt_set() -> MachineSet:
    """xyzac-trt with its bundled example error set."""
    return MachineSet("xyzac-trt", bundled_errors("xyzac-trt"))


@pytest.fixture(scope="session")
def machine_sets(hu40t_set: MachineSet, trt_set: MachineSet) -> dict[str, MachineSet]:
    """Both bundled machines with their bundled errors, by name."""
    return {"hu40t": hu40t_set, "xyzac-trt": trt_set}


@pytest.fixture(scope="session")
def zero_sets() -> dict[str, MachineSet]:
    """Both bundled machines without errors, by name."""
    return {name: MachineSet(name, ErrorSet.zero()) for name in ("hu40t", "xyzac-trt")}


@pytest.fixture(scope="session")
def corpus():
    """The corpus folder (skips when it is not beside the checkout)."""
    require(CORPUS)
    return CORPUS
