"""Verification: re-simulate a compensated program on the actual machine against the original.

Works for any compensated file, ours or not. Both programs are read with the same reader; the
original's motion points (block end points and linearised arc points) are the desired cutter
locations. The compensated program's motion points are matched to them in order: a point within
the match tolerance of the next original point is that point's compensated command; points
before it are intermediate points of the original segment, and their target is their projection
on that segment (in axis space, or in program space for TCP programs). The residual of every
compensated point is the volumetric error twist of the actual machine at the compensated command
relative to the target's DCL, split into its compensable part and the rotation the axes cannot
produce (:func:`machtool.compensation.split_residual`).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import qpsolvers
from qpsolvers.warnings import SparseConversionWarning

from machtool.compensation import split_residual
from machtool.ephemeral import EphemeralOptions, MachineSet, PointCompensator
from machtool.exceptions import GcodeError
from machtool.gcode import BlockKind, ProgramReader


@dataclass(frozen=True)
class VerificationResult:
    """Residuals of a compensated program.

    Attributes:
        lines: Line of each compensated point in the compensated file, (M,).
        original_lines: Line of its target in the original file, (M,).
        inserted: Whether the point is an intermediate point (target inside a segment), (M,).
        before: Twist of the original command at its own DCL [m, rad], (M, 6) (for intermediate
            points, of the interpolated original command).
        residual: Twist at the compensated command [m, rad], (M, 6).
        compensable: Its compensable part [m, rad], (M, 6).
        uncompensable: The rotation the rotary axes cannot produce [m, rad], (M, 6).
        unchanged: Whether the point is exactly the original's (a block written unchanged,
            e.g. before every axis was commanded), (M,).
        beyond_resolution: The compensable residual that no change of the written words within
            half their last digit could produce [m, rad], (M, 6): what is left once the rounding
            of the output is accounted for (zero for a file as good as its resolution allows).
    """

    lines: np.ndarray
    original_lines: np.ndarray
    inserted: np.ndarray
    before: np.ndarray
    residual: np.ndarray
    compensable: np.ndarray
    uncompensable: np.ndarray
    unchanged: np.ndarray
    beyond_resolution: np.ndarray

    @property
    def worst(self) -> int:
        """Index of the changed point with the largest compensable residual (lengths in m and
        angles in rad added, as in the least squares); −1 if no point changed."""
        norms = np.where(self.unchanged, -1.0, np.linalg.norm(self.compensable, axis=1))
        return int(np.argmax(norms)) if np.any(~self.unchanged) else -1


def _motion_points(path: Path, options: EphemeralOptions, axes: tuple[str, ...]
                   ) -> tuple[np.ndarray, np.ndarray, list[float | None], np.ndarray]:
    """All motion points [mm, deg] of a program, their lines, tool lengths [mm] and whether
    they were written in inches."""
    reader_options = options.reader_options
    points: list[tuple[float, ...]] = []
    lines: list[int] = []
    tools: list[float | None] = []
    inch: list[bool] = []
    with open(path, encoding="utf-8", errors="surrogateescape", newline="") as stream:
        reader = ProgramReader(stream, axes=axes, file=str(path), options=reader_options)
        for block in reader.blocks():
            if block.kind is not BlockKind.MOTION:
                continue
            tool = options.tool_length
            if tool is None and block.tool is not None:
                tool = options.tool_table.get(block.tool)
            for point in block.points:
                points.append(point)
                lines.append(block.line)
                tools.append(tool)
                inch.append(block.inch)
    if not points:
        return np.empty((0, len(axes))), np.empty(0, dtype=int), [], np.empty(0, dtype=bool)
    return np.array(points), np.array(lines), tools, np.array(inch)


def _nearest_on_path(machine, compensator: PointCompensator, Qc: np.ndarray, start: np.ndarray,
                     end: np.ndarray, samples: int = 64) -> np.ndarray:
    """Program points on the original segments nearest to the actual tool tips.

    Args:
        machine: The actual machine.
        compensator: Maps program values to axes.
        Qc: Compensated axis commands [m, rad], (M, n).
        start: Segment starts [mm, deg], (M, n).
        end: Segment ends [mm, deg], (M, n).
        samples: Samples of the nominal tool-tip path per segment.

    Returns:
        Target program values [mm, deg], (M, n): the segment point whose nominal tool tip (in the
        workpiece frame) is nearest to where the actual tool tip is.
    """
    _, tip = machine.tool_in_workpiece(Qc, actual=True)
    t = np.linspace(0.0, 1.0, samples + 1)
    path = start[:, None] + t[None, :, None] * (end - start)[:, None]  # (M, S, n)
    flat = compensator.axes_of(machine, path.reshape(-1, path.shape[-1]))
    _, nominal = machine.tool_in_workpiece(flat, actual=False)
    nominal = nominal.reshape(len(Qc), samples + 1, 3)
    k = np.argmin(np.linalg.norm(nominal - tip[:, None], axis=2), axis=1)
    lo, hi = np.maximum(k - 1, 0), np.minimum(k + 1, samples)
    rows = np.arange(len(Qc))
    a, b = nominal[rows, lo], nominal[rows, hi]
    chord = b - a
    length2 = np.einsum("ij,ij->i", chord, chord)
    u = np.clip(np.einsum("ij,ij->i", tip - a, chord) / np.where(length2 > 0, length2, 1.0),
                0.0, 1.0)
    fraction = t[lo] + u * (t[hi] - t[lo])
    return start + fraction[:, None] * (end - start)


def _best_on_path(machine, compensator: PointCompensator, Qc: np.ndarray, start: np.ndarray,
                  end: np.ndarray, lever: float) -> tuple[np.ndarray, np.ndarray]:
    """Targets of intermediate points: the segment point that best explains the actual pose.

    Starts from the point whose nominal tool tip is nearest to the actual one, then takes
    Gauss–Newton steps on the path parameter that minimise
    ``‖compensable position residual‖² + lever² ‖compensable angle residual‖²``: along a move
    that turns the rotary axes, a shift along the path changes the desired orientation too.

    Returns:
        The targets [mm, deg], (M, n), and the derivative of the compensable residual with
        respect to the path parameter there [m, rad], (M, 6).
    """
    target = _nearest_on_path(machine, compensator, Qc, start, end)
    span = end - start
    h = 1e-6
    weight = np.array([1.0, 1.0, 1.0, lever * 1e-3, lever * 1e-3, lever * 1e-3])
    for _ in range(4):  # Gauss-Newton on the path parameter; the path may turn
        Q0 = compensator.axes_of(machine, target)
        Qh = compensator.axes_of(machine, target + h * span)
        r0, _ = split_residual(machine, Qc, machine.twists(Qc, targets=Q0), Q0)
        rh, _ = split_residual(machine, Qc, machine.twists(Qc, targets=Qh), Qh)
        g = (rh - r0) / h * weight
        w0 = r0 * weight
        gg = np.einsum("ij,ij->i", g, g)
        step = np.where(gg > 0, -np.einsum("ij,ij->i", g, w0) / np.where(gg > 0, gg, 1.0), 0.0)
        target = target + step[:, None] * span
        if np.max(np.abs(step)) < 1e-12:
            break
    return target, g / weight


def _half_units(options: EphemeralOptions, rotary: np.ndarray, inch: np.ndarray) -> np.ndarray:
    """Half a unit of the last written digit per point and axis, in program units [mm, deg]."""
    writer = options.writer
    mm = 0.5 * 10.0 ** -writer.length_decimals
    inches = 0.5 * 10.0 ** -writer.inch_decimals * 25.4
    angle = 0.5 * 10.0 ** -writer.angle_decimals
    linear = np.where(inch, inches, mm)[:, None]
    return np.where(rotary[None, :], angle, linear)


def _beyond_resolution(machine, compensator: PointCompensator, C: np.ndarray, Q0: np.ndarray,
                       compensable: np.ndarray, half: np.ndarray, tangents: np.ndarray
                       ) -> np.ndarray:
    """Compensable residual left after the best change of the written words within ±half.

    The residual changes by ``J_p δ`` for a change ``δ`` of the program words, ``J_p`` the
    Jacobian with respect to the program values (axis Jacobian times d(axes)/d(program), by
    central differences of the program → axes map, exact for the axes frame). For an
    intermediate point the position of its target along the path is free as well (one more,
    unbounded, column: ``tangents``). The residual that no such change explains is returned:
    the box-constrained least squares (a QP, :func:`_bounded_residual`).
    """
    Qc = compensator.axes_of(machine, C)
    _, J = machine.twists_and_jacobians(Qc, targets=Q0)
    n = C.shape[1]
    D = np.empty((len(C), n, n))
    for k in range(n):
        h = np.zeros(n)
        h[k] = 1e-4
        D[:, :, k] = (compensator.axes_of(machine, C + h) - compensator.axes_of(machine, C - h)) \
            / 2e-4
    Jp = J @ D
    JT = np.swapaxes(Jp, 1, 2)
    delta = np.linalg.solve(JT @ Jp, JT @ compensable[:, :, None])[:, :, 0]
    explained = (Jp @ np.clip(delta, -half, half)[:, :, None])[:, :, 0]
    left = compensable - explained
    # Where clipping leaves something (or the target may slide along its path), the clipped
    # least squares is not the box-constrained optimum: solve the bounded least squares.
    sliding = np.any(tangents != 0.0, axis=1)
    for i in np.flatnonzero(np.any(np.abs(delta) > half, axis=1) | sliding):
        left[i] = _bounded_residual(Jp[i], compensable[i], half[i],
                                    tangents[i] if sliding[i] else None)
    return left


def _bounded_residual(Jp: np.ndarray, residual: np.ndarray, half: np.ndarray,
                      tangent: np.ndarray | None = None) -> np.ndarray:
    """``r − J_p δ*`` with ``δ* = argmin ‖J_p δ − r‖`` over ``|δ_i| ≤ half_i`` (qpsolvers, OSQP).

    With a ``tangent``, one more unbounded variable moves the target along its path. The
    problem is scaled (δ in units of ``half``, the residual to unit norm) so that OSQP's
    tolerances are relative to the quantities at hand.
    """
    norm = float(np.linalg.norm(residual))
    if norm == 0.0:
        return residual.copy()
    columns = Jp * half[None, :]
    bound = np.ones(len(half))
    if tangent is not None:
        scale = float(np.linalg.norm(tangent)) or 1.0
        columns = np.column_stack((columns, tangent / scale * norm))
        bound = np.append(bound, 1e9)
    with warnings.catch_warnings():
        # A 6×6 problem: qpsolvers' advice to build sparse matrices does not apply, and OSQP's
        # notice about a future default is not the user's business.
        warnings.simplefilter("ignore", SparseConversionWarning)
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        u = qpsolvers.solve_ls(columns / norm, residual / norm, lb=-bound, ub=bound,
                               solver="osqp", eps_abs=1e-10, eps_rel=1e-10, polishing=False,
                               max_iter=100000)
    if u is None:  # no solution reported: nothing is explained
        return residual.copy()
    u = np.clip(u, -bound, bound)
    return residual - columns @ u


def verify_program(
    machines: MachineSet,
    original: str | os.PathLike[str],
    compensated: str | os.PathLike[str],
    options: EphemeralOptions | None = None,
    *,
    match_length: float = 2.0,
    match_angle: float = 0.2,
    lever: float = 100.0,
) -> VerificationResult:
    """Residual twist of every point of a compensated program.

    Args:
        machines: The actual machine and its errors.
        original: The original program.
        compensated: The compensated program.
        options: Reader options, program frame and tool lengths (as used to compensate).
        match_length: A compensated point matches an original point when its linear axes are
            within this distance [mm] ...
        match_angle: ... and its rotary axes within this angle [deg].
        lever: Characteristic length weighting angles against lengths when the target of an
            intermediate point is chosen along its segment [mm].

    Returns:
        The residuals.

    Raises:
        GcodeError: If a program cannot be read or the two programs do not match.
    """
    options = options or EphemeralOptions()
    compensator = PointCompensator(machines, options)
    axes = compensator.axis_names
    rotary = compensator.rotary
    P, p_lines, p_tools, _ = _motion_points(Path(original), options, axes)
    C, c_lines, _, c_inch = _motion_points(Path(compensated), options, axes)
    scale = np.where(rotary, match_angle, match_length)
    matched = np.full(len(C), -1)   # original point index of a matched point
    segment = np.full(len(C), -1)   # original point index ending the segment of an inserted one
    i = 0  # next original point
    for j in range(len(C)):
        if i >= len(P):
            raise GcodeError(str(compensated), int(c_lines[j]), "",
                             "more motion points than the original program can explain")
        if np.all(np.abs(C[j] - P[i]) <= scale):
            matched[j] = i
            i += 1
        else:
            segment[j] = i
    if i != len(P):
        raise GcodeError(str(compensated), int(c_lines[-1]) if len(c_lines) else 0, "",
                         f"{len(P) - i} motion points of the original program have no "
                         "compensated counterpart")
    inserted = segment >= 0
    original_lines = p_lines[np.where(inserted, segment, matched)]
    starts = np.vstack((P[:1], P[:-1]))  # start of the segment ending at each original point
    before = np.empty((len(C), 6))
    residual = np.empty((len(C), 6))
    compensable = np.empty((len(C), 6))
    uncompensable = np.empty((len(C), 6))
    beyond = np.empty((len(C), 6))
    tool_by_line = dict(zip(p_lines.tolist(), p_tools, strict=True))
    tool_keys = [tool_by_line.get(int(line)) for line in original_lines]
    for tool in set(tool_keys):
        mask = np.array([t == tool for t in tool_keys])
        machine = machines.get(tool)
        Qc = compensator.axes_of(machine, C[mask])
        index = np.flatnonzero(mask)
        targets = np.empty_like(C[mask])
        tangents = np.zeros((len(index), 6))
        ends = matched[index] >= 0
        targets[ends] = P[matched[index[ends]]]
        if np.any(~ends):
            ins = index[~ends]
            targets[~ends], tangents[~ends] = _best_on_path(
                machine, compensator, Qc[~ends], starts[segment[ins]], P[segment[ins]], lever)
        Q0 = compensator.axes_of(machine, targets)
        before[mask] = machine.twists(Q0)
        residual[mask] = machine.twists(Qc, targets=Q0)
        compensable[mask], uncompensable[mask] = split_residual(machine, Qc, residual[mask], Q0)
        half = _half_units(options, rotary, c_inch[mask])
        beyond[mask] = _beyond_resolution(machine, compensator, C[mask], Q0,
                                          compensable[mask], half, tangents)
    unchanged = np.zeros(len(C), dtype=bool)
    ends = matched >= 0
    unchanged[ends] = np.all(C[ends] == P[matched[ends]], axis=1)
    return VerificationResult(c_lines, original_lines, inserted, before, residual, compensable,
                              uncompensable, unchanged, beyond)
