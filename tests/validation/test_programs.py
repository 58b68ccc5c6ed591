"""The test-part programs (§4.5, Fig. 4-4) and probing plan (Fig. 4-9): read back by the G-code
reader, re-simulated on the nominal machine, compensated and verified by the real pipeline."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from machtool.cli.main import main
from machtool.ephemeral import EphemeralOptions, MachineSet
from machtool.errors.io import load_error_file
from machtool.exceptions import InvalidOptionError, OutputFileError
from machtool.gcode import ProgramReader, ReaderOptions
from machtool.validation import PlacedPattern, UnreachableIndexationError, thesis_pattern
from machtool.validation.programs import (
    PLAN_COLUMNS,
    SlotOptions,
    build_test_part,
    write_test_part,
)
from machtool.verify import verify_program

MACHINES = Path(__file__).resolve().parents[2] / "machines"


@pytest.fixture(scope="module")
def machines() -> MachineSet:
    return MachineSet("hu40t", load_error_file(MACHINES / "hu40t" / "errors-second.yaml"))


@pytest.fixture(scope="module")
def part(machines):
    return build_test_part(machines, [PlacedPattern.thesis(n) for n in range(1, 8)])


def _blocks(text: str) -> list:
    reader = ProgramReader(io.StringIO(text), axes=("X", "Y", "Z", "B", "C"), file="part.nc",
                           options=ReaderOptions())
    return list(reader.blocks())


def test_programs_are_read_by_the_pipeline_reader(part) -> None:
    for text in (part.reference_and_uncompensated, part.compensated_source):
        blocks = _blocks(text)
        assert blocks
        assert text.startswith("%\n") and text.endswith("M30\n%\n")
    assert part.tool_table == {1: pytest.approx(137.9), 2: pytest.approx(212.48)}


def _tool_tips(machines: MachineSet, text: str) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(comment of the half, axis values [m, rad], tool tip in W [m]) of every feed block."""
    lines = text.splitlines()
    out = []
    comment, tool = "", 137.9
    state = {"X": 0.0, "Y": 0.0, "Z": 0.0, "B": 0.0, "C": 0.0}
    for line in lines:
        if line.startswith("(PATTERN"):
            comment = line
        if line.startswith("T2"):
            tool = 212.48
        if not line.startswith(("G0", "G1")):
            continue
        for word in line.split()[1:]:
            if word[0] in state:
                state[word[0]] = float(word[1:])
        q = np.array([state["X"] / 1e3, state["Y"] / 1e3, state["Z"] / 1e3,
                      np.radians(state["B"]), np.radians(state["C"])])
        if line.startswith("G1"):
            out.append((comment, q, tool))
    result = []
    for tool in {t for _, _, t in out}:
        mine = [(c, q) for c, q, t in out if t == tool]
        _, p = machines.get(tool).tool_in_workpiece(np.array([q for _, q in mine]),
                                                    actual=False)
        result += [(c, q, pk) for (c, q), pk in zip(mine, p, strict=True)]
    return result


def test_the_halves_meet_at_the_pattern_point_with_their_indexations(machines, part) -> None:
    """Re-simulated: the cut of each half of slot U ends at the pattern's point (tool tip in W)
    with its own indexation; R's halves both use the first one; cuts run towards the middle."""
    tips = _tool_tips(machines, part.reference_and_uncompensated)
    for n in range(1, 8):
        placed = PlacedPattern.thesis(n)
        pattern = placed.pattern
        for half, rotary in ((1, pattern.first), (2, pattern.second)):
            cut = [t for t in tips if t[0] == f"(PATTERN {n} SLOT U HALF {half}: APPROACH)"]
            assert len(cut) == 3  # plunge, cut, retract
            np.testing.assert_allclose(cut[1][2], placed.point, atol=1e-7)
            np.testing.assert_allclose(cut[1][1][3:], rotary, atol=1e-7)
            np.testing.assert_allclose(np.linalg.norm(cut[1][2] - cut[0][2]), 0.015, atol=1e-7)
        reference = [t for t in tips if t[0].startswith(f"(PATTERN {n} SLOT R")]
        for t in reference:
            np.testing.assert_allclose(t[1][3:], pattern.first, atol=1e-7)


def test_every_indexation_is_made_at_the_safe_height(part) -> None:
    lines = part.reference_and_uncompensated.splitlines()
    safe = [line for line in lines if line.startswith("G0 Z")]
    height = float(safe[0].split("Z")[1])
    assert height > 250.0  # above the sphere of the part (pattern 7 lies 210 mm from F)
    for k, line in enumerate(lines):
        if line.startswith("G0 B"):
            assert lines[k - 1] == f"G0 Z{safe[0].split('Z')[1]}"


def test_compensated_slots_pass_verify(tmp_path, machines) -> None:
    files = write_test_part(machines, [PlacedPattern.thesis(n) for n in (3, 6)], tmp_path)
    result = verify_program(machines, files.compensated_source, files.compensated,
                            EphemeralOptions(tool_table={1: 137.9, 2: 212.48}))
    assert not result.out_of_tolerance(None, None).size
    assert not result.nothing_compensated
    assert files.summary.max_before_length > 100e-6  # 2·|EX0C| region, µm scale
    status = main(["verify", "hu40t", "--errors", str(MACHINES / "hu40t" / "errors-second.yaml"),
                   "--original", str(files.compensated_source), "--compensated",
                   str(files.compensated), "--tool-table", str(files.tool_table)])
    assert status == 0


def test_probing_plan_points_lie_on_the_slot_surfaces_outside_area_a(machines, part) -> None:
    rows = list(csv.reader(io.StringIO(",".join(PLAN_COLUMNS) + "\n" + "\n".join(
        ",".join(map(str, r)) for r in part.plan))))[1:]
    assert len(rows) == 3 * 2 * 4 * 5 + 3 * 2 * 2 * 2  # end-mill: 4 points a half; flank: 2
    nominal = {length: machines.get(length).with_errors(None) for length in (137.9, 212.48)}
    for row in rows:
        number, slot = int(row[0][:-1]), row[0][-1]
        placed = PlacedPattern.thesis(number)
        machine = nominal[round(placed.tool_length * 1e3, 2)]
        q = np.array([float(v) / 1e3 for v in row[3:6]] + [np.radians(float(row[9])),
                                                             np.radians(float(row[10]))])
        _, p = machine.tool_in_workpiece(q[None], actual=False)
        centre = machine.inverse_kinematics(np.asarray(placed.point), placed.pattern.first)
        distance_along = abs(q[1] - centre[1])  # the slot runs along machine Y
        assert distance_along >= 0.005 + 0.003 - 1e-9  # area A and the stylus radius
        offset = {"R": -1, "U": 0, "C": 1}[slot] * 0.015
        if row[2].startswith("bottom"):
            assert q[2] == pytest.approx(centre[2], abs=1e-9)
            assert q[0] == pytest.approx(centre[0] + offset, abs=1e-9)
        else:
            assert q[2] == pytest.approx(centre[2] - 0.0004, abs=1e-9)
            assert q[0] == pytest.approx(centre[0] + offset + 0.0047625, abs=1e-9)
        assert np.isfinite(p).all()


def test_bad_inputs(tmp_path, machines) -> None:
    with pytest.raises(OutputFileError, match="does not exist"):
        write_test_part(machines, [PlacedPattern.thesis(3)], tmp_path / "missing")
    far = PlacedPattern(thesis_pattern(3), (0.0, 0.0, 0.345), 0.1379)
    with pytest.raises(UnreachableIndexationError, match=r"half 1.*X ="):
        build_test_part(machines, [far])
    with pytest.raises(InvalidOptionError, match="length"):
        SlotOptions(length=0.01)
    with pytest.raises(InvalidOptionError, match="depth"):
        SlotOptions(depth=float("nan"))
    assert not list(tmp_path.iterdir())
