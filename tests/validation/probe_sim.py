"""A probe simulated on the actual machine (shared by the validation tests): the actual pose of
the tool that cut each planned point (the half's indexation, its tip ``lever`` down its axis and
``radius`` in along the surface normal from the point, the plan's last columns), seen in the
probing coordinates (first indexation), moves the point of the tool that touched it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from machtool.ephemeral import MachineSet
from machtool.errors.errorset import ErrorSet
from machtool.validation import PlacedPattern
from machtool.validation.programs import PLAN_COLUMNS


def plan_csv(rows: Sequence[Sequence[object]]) -> str:
    """CSV text of plan rows (header :data:`PLAN_COLUMNS`)."""
    return ",".join(PLAN_COLUMNS) + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n"


def _cut_shift(nominal, actual, q_probe: np.ndarray, rotary: np.ndarray, normal: np.ndarray,
               radius: float, lever: float) -> np.ndarray:
    """Displacement [m] in the probing coordinates of a planned point cut by the tool point
    ``radius`` [m] off the axis along the normal and ``lever`` [m] up it (0, 0: the tip)."""
    R1, c = nominal.tool_in_workpiece(q_probe[None], actual=False)
    R_h, _ = nominal.tool_in_workpiece(
        nominal.inverse_kinematics(c[0], rotary)[None], actual=False)
    tip = c[0] + radius * (R1[0] @ normal) - lever * R_h[0][:, 2]
    q_cut = nominal.inverse_kinematics(tip, rotary)
    R_n, p_n = nominal.tool_in_workpiece(q_cut[None], actual=False)
    R_a, p_a = actual.tool_in_workpiece(q_cut[None])
    offset = R_n[0].T @ (c[0] - p_n[0])  # the contact point in the tool frame
    return R1[0].T @ (p_a[0] + R_a[0] @ offset - c[0])


def simulate_probe(machines: MachineSet, errors: ErrorSet, plan: Sequence[Sequence[object]],
                   placed: Mapping[str, PlacedPattern]
                   ) -> tuple[list[list[object]], dict[tuple[str, str], list[np.ndarray]]]:
    """Probed rows [mm] of ``plan`` on the machine with ``errors``, and the nominal contact
    points in W [m] of each U slot's second half by (pattern, surface)."""
    rows, centres = [], {}
    actuals: dict[float, object] = {}
    for row in plan:
        name, slot, half = str(row[0])[:-1], str(row[0])[-1], int(row[1])
        p = placed[name]
        length = round(p.tool_length * 1e3, 6)
        nominal = machines.get(length)
        actual = actuals.setdefault(length, nominal.with_errors(errors))
        rotary = p.pattern.first if (slot == "R" or half == 1) else p.pattern.second
        q_probe = np.r_[np.array(row[3:6], float) * 1e-3, p.pattern.first]
        _, w = nominal.tool_in_workpiece(q_probe[None], actual=False)
        radius, lever = (float(v) * 1e-3 for v in row[11:13])
        shift = _cut_shift(nominal, actual, q_probe, np.asarray(rotary),
                           np.array(row[6:9], float), radius, lever)
        if slot == "U" and half == 2:
            centres.setdefault((name, str(row[2]).split("-")[0]), []).append(w[0])
        rows.append([*row[:3], *((np.array(row[3:6], float) + shift * 1e3).tolist()), *row[6:]])
    return rows, centres
