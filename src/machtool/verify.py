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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from machtool.compensation import split_residual
from machtool.ephemeral import EphemeralOptions, MachineSet, ProgramFrame, _Compensator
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
    """

    lines: np.ndarray
    original_lines: np.ndarray
    inserted: np.ndarray
    before: np.ndarray
    residual: np.ndarray
    compensable: np.ndarray
    uncompensable: np.ndarray

    @property
    def worst(self) -> int:
        """Index of the point with the largest compensable residual (lengths in m and angles in
        rad added, as in the least squares)."""
        return int(np.argmax(np.linalg.norm(self.compensable, axis=1)))


def _motion_points(path: Path, options: EphemeralOptions, axes: tuple[str, ...]
                   ) -> tuple[np.ndarray, np.ndarray, list[float | None]]:
    """All motion points [mm, deg] of a program, their lines and tool lengths [mm]."""
    reader_options = options.reader
    if options.program_frame is ProgramFrame.TCP and not reader_options.allow_tcp:
        from dataclasses import replace

        reader_options = replace(reader_options, allow_tcp=True)
    points: list[tuple[float, ...]] = []
    lines: list[int] = []
    tools: list[float | None] = []
    starts: list[tuple[float, ...]] = []
    with open(path, encoding="utf-8", errors="surrogateescape", newline="") as stream:
        reader = ProgramReader(stream, axes=axes, file=str(path), options=reader_options)
        for block in reader.blocks():
            if block.kind is not BlockKind.MOTION:
                continue
            tool = options.tool_length
            if tool is None and block.tool is not None:
                tool = options.tool_table.get(block.tool)
            previous = block.start
            for point in block.points:
                starts.append(previous)
                points.append(point)
                lines.append(block.line)
                tools.append(tool)
                previous = point
    if not points:
        return np.empty((0, len(axes))), np.empty(0, dtype=int), []
    return np.array(points), np.array(lines), tools


def verify_program(
    machines: MachineSet,
    original: str | os.PathLike[str],
    compensated: str | os.PathLike[str],
    options: EphemeralOptions | None = None,
    *,
    match_length: float = 2.0,
    match_angle: float = 0.2,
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

    Returns:
        The residuals.

    Raises:
        GcodeError: If a program cannot be read or the two programs do not match.
    """
    options = options or EphemeralOptions()
    compensator = _Compensator(machines, options)
    axes = compensator.axis_names
    rotary = compensator.rotary
    P, p_lines, p_tools = _motion_points(Path(original), options, axes)
    C, c_lines, _ = _motion_points(Path(compensated), options, axes)
    scale = np.where(rotary, match_angle, match_length)
    targets = np.empty_like(C)
    original_lines = np.empty(len(C), dtype=int)
    inserted = np.zeros(len(C), dtype=bool)
    i = 0  # next original point
    previous = P[0] if len(P) else None
    for j in range(len(C)):
        if i >= len(P):
            raise GcodeError(str(compensated), int(c_lines[j]), "",
                             "more motion points than the original program can explain")
        if np.all(np.abs(C[j] - P[i]) <= scale):
            targets[j] = P[i]
            original_lines[j] = p_lines[i]
            previous = P[i]
            i += 1
            continue
        start = previous if j > 0 and previous is not None else P[i]
        direction = P[i] - start
        norm = float(direction @ direction)
        t = float(np.clip((C[j] - start) @ direction / norm, 0.0, 1.0)) if norm > 0 else 1.0
        targets[j] = start + t * (P[i] - start)
        original_lines[j] = p_lines[i]
        inserted[j] = True
    if i != len(P):
        raise GcodeError(str(compensated), int(c_lines[-1]) if len(c_lines) else 0, "",
                         f"{len(P) - i} motion points of the original program have no "
                         "compensated counterpart")
    before = np.empty((len(C), 6))
    residual = np.empty((len(C), 6))
    compensable = np.empty((len(C), 6))
    uncompensable = np.empty((len(C), 6))
    tool_by_line = dict(zip(p_lines.tolist(), p_tools, strict=True))
    tool_keys = [tool_by_line.get(int(line)) for line in original_lines]
    for tool in set(tool_keys):
        mask = np.array([t == tool for t in tool_keys])
        machine = machines.get(tool)
        Q0 = compensator.axes_of(machine, targets[mask])
        Qc = compensator.axes_of(machine, C[mask])
        before[mask] = machine.twists(Q0)
        residual[mask] = machine.twists(Qc, targets=Q0)
        compensable[mask], uncompensable[mask] = split_residual(machine, Qc, residual[mask], Q0)
    return VerificationResult(c_lines, original_lines, inserted, before, residual, compensable,
                              uncompensable)
