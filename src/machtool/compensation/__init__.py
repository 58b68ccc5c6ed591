"""Compensation: axis corrections that cancel the predicted volumetric error.

- :mod:`~machtool.compensation.regular`: the regular Gauss–Newton compensation (Eq. 3-17).
- :mod:`~machtool.compensation.relevance`: processes, filtration ``F``, feature frames and
  the projection ``H`` (Table 5-1, Eq. 5-8..5-10, 5-21..5-25).
- :mod:`~machtool.compensation.damping`: singular-value damping near singularities.
- :mod:`~machtool.compensation.qp`: the per-point least squares as a QP (build / solve).
- :mod:`~machtool.compensation.optimised`: the optimised compensation (Eq. 5-12, SPEC §5).
- :mod:`~machtool.compensation.compensability`: ratios, residuals and flags (Eq. 5-19, 5-20).
- :mod:`~machtool.compensation.strategy`: what the program pipeline is handed.
"""

from machtool.compensation.compensability import (
    Compensability,
    CompensabilitySummary,
    Criteria,
    Flag,
    assess,
)
from machtool.compensation.damping import Damping, parse_damping
from machtool.compensation.optimised import OptimisedCompensation
from machtool.compensation.regular import (
    CompensationResult,
    RegularCompensation,
    compensate,
    split_residual,
)
from machtool.compensation.relevance import (
    ConeFrustumFrame,
    FixedFrame,
    Process,
    Relevance,
    ToolFrame,
    parse_components,
    relevant_twists,
)
from machtool.compensation.strategy import CompensationStrategy

__all__ = [
    "Compensability",
    "CompensabilitySummary",
    "CompensationResult",
    "CompensationStrategy",
    "ConeFrustumFrame",
    "Criteria",
    "Damping",
    "FixedFrame",
    "Flag",
    "OptimisedCompensation",
    "Process",
    "RegularCompensation",
    "Relevance",
    "ToolFrame",
    "assess",
    "compensate",
    "parse_components",
    "parse_damping",
    "relevant_twists",
    "split_residual",
]
