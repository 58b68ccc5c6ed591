"""Arc linearisation against closed forms: circles, sagitta, R-form, full circles, helices,
planes and directions."""

from __future__ import annotations

import math

import pytest
from gcode_helpers import BC, motions, read_blocks

from machtool.exceptions import GcodeError, UnsupportedBlockError
from machtool.gcode import (
    Motion,
    Plane,
    arc_centre_from_radius,
    linearise_arc,
    segments_for_tolerance,
)

NORMAL = {Plane.XY: (0.0, 0.0, 1.0), Plane.ZX: (0.0, 1.0, 0.0), Plane.YZ: (1.0, 0.0, 0.0)}


def arc_block(program: str, **options: object):
    """The last MOTION block of a program."""
    return motions(read_blocks(program, BC, **options))[-1]


def sagittas(start, points, centre, ia, ib):
    """Sagitta of every chord: radius minus the distance from the centre to the chord middle."""
    out = []
    prev = start
    for p in points:
        r = math.hypot(p[ia] - centre[0], p[ib] - centre[1])
        mid = ((prev[ia] + p[ia]) / 2 - centre[0], (prev[ib] + p[ib]) / 2 - centre[1])
        out.append(r - math.hypot(*mid))
        prev = p
    return out


def unwrapped_sweep(start, points, centre, ia, ib) -> float:
    angle = math.atan2(start[ib] - centre[1], start[ia] - centre[0])
    total = 0.0
    for p in points:
        a = math.atan2(p[ib] - centre[1], p[ia] - centre[0])
        step = (a - angle + math.pi) % (2 * math.pi) - math.pi
        total += step
        angle = a
    return total


@pytest.mark.parametrize("tol", [0.1, 0.01, 0.001, 0.0001])
def test_quarter_circle_on_circle_within_sagitta(tol: float) -> None:
    b = arc_block("G0 X10 Y0\nG3 X0 Y10 I-10 J0 F100\n", arc_tolerance=tol)
    assert b.motion is Motion.ARC_CCW
    for p in b.points:
        assert math.hypot(p[0], p[1]) == pytest.approx(10.0, abs=1e-9)
    s = sagittas(b.start, b.points, (0.0, 0.0), 0, 1)
    assert max(s) <= tol + 1e-12
    # Not more chords than needed: one chord fewer would exceed the tolerance.
    n = len(b.points)
    assert 10.0 * (1 - math.cos(math.pi / 2 / (n - 1) / 2)) > tol if n > 1 else True
    assert unwrapped_sweep(b.start, b.points, (0.0, 0.0), 0, 1) == pytest.approx(math.pi / 2)
    assert b.points[-1] == (0.0, 10.0, 0.0, 0.0, 0.0)


def test_clockwise_takes_the_other_way_round() -> None:
    b = arc_block("G0 X10 Y0\nG2 X0 Y10 I-10 J0 F100\n")
    assert b.motion is Motion.ARC_CW
    assert unwrapped_sweep(b.start, b.points, (0.0, 0.0), 0, 1) == pytest.approx(-1.5 * math.pi)


def test_r_form_short_and_long_arcs() -> None:
    h = math.sqrt(49 - 25)
    short = arc_block("G0 X0 Y0\nG2 X10 Y0 R7\n", arc_tolerance=1e-4)
    long_ = arc_block("G0 X0 Y0\nG2 X10 Y0 R-7\n", arc_tolerance=1e-4)
    for b, centre, sweep in ((short, (5.0, -h), None), (long_, (5.0, h), None)):
        for p in b.points:
            assert math.hypot(p[0] - centre[0], p[1] - centre[1]) == pytest.approx(7.0, abs=1e-9)
        assert sweep is None
    s_sweep = unwrapped_sweep(short.start, short.points, (5.0, -h), 0, 1)
    l_sweep = unwrapped_sweep(long_.start, long_.points, (5.0, h), 0, 1)
    assert -math.pi < s_sweep < 0
    assert -2 * math.pi < l_sweep < -math.pi
    assert s_sweep + l_sweep == pytest.approx(-2 * math.pi)
    # The short clockwise arc from (0,0) to (10,0) bulges up to y = 7 - h, the long one to 7 + h.
    assert max(p[1] for p in short.points) == pytest.approx(7 - h, abs=1e-3)
    assert max(p[1] for p in long_.points) == pytest.approx(7 + h, abs=1e-3)
    ccw = arc_block("G0 X0 Y0\nG3 X10 Y0 R7\n")
    assert min(p[1] for p in ccw.points) == pytest.approx(-(7 - h), abs=1e-3)


def test_r_form_half_circle_with_rounding() -> None:
    # Chord = 2R up to the last digit: read as a half circle.
    b = arc_block("G0 X-1.5 Y0\nG2 X1.5 Y0 R1.49999\n")
    assert max(p[1] for p in b.points) == pytest.approx(1.5, abs=1e-3)


def test_full_circle_with_ijk() -> None:
    b = arc_block("G0 X10 Y0\nG2 X10 Y0 I-5 J0\n", arc_tolerance=0.001)
    for p in b.points:
        assert math.hypot(p[0] - 5, p[1]) == pytest.approx(5.0, abs=1e-9)
    assert unwrapped_sweep(b.start, b.points, (5.0, 0.0), 0, 1) == pytest.approx(-2 * math.pi)
    assert b.points[-1] == b.start


def test_full_circle_without_axis_words() -> None:
    b = arc_block("G0 X10 Y0\nG3 I-5\n")
    assert b.points[-1] == b.start
    assert unwrapped_sweep(b.start, b.points, (5.0, 0.0), 0, 1) == pytest.approx(2 * math.pi)


def test_turns_word_p() -> None:
    b = arc_block("G0 X10 Y0\nG2 X10 Y0 I-5 J0 P2\n")
    assert unwrapped_sweep(b.start, b.points, (5.0, 0.0), 0, 1) == pytest.approx(-4 * math.pi)


def test_helix_and_rotary_interpolated_with_the_angle() -> None:
    b = arc_block("G0 X10 Y0 Z0 B0\nG3 X0 Y10 Z5 B30 I-10 J0\n")
    start_angle = 0.0
    for p in b.points:
        t = (math.atan2(p[1], p[0]) - start_angle) / (math.pi / 2)
        assert p[2] == pytest.approx(5 * t, abs=1e-9)
        assert p[3] == pytest.approx(30 * t, abs=1e-9)
        assert p[4] == 0.0
    assert b.points[-1] == (0.0, 10.0, 5.0, 30.0, 0.0)


@pytest.mark.parametrize(
    ("program", "plane"),
    [
        ("G17 G0 X-10 Y0 Z0\n{g} X10 Y0 R10\n", Plane.XY),
        ("G18 G0 X-10 Y0 Z0\n{g} X10 Z0 R10\n", Plane.ZX),
        ("G19 G0 X0 Y-10 Z0\n{g} Y10 Z0 R10\n", Plane.YZ),
        ("G17 G0 X10 Y0 Z0\n{g} X0 Y10 I-10 J0\n", Plane.XY),
        ("G18 G0 X0 Y0 Z10\n{g} X10 Z0 I0 K-10\n", Plane.ZX),
        ("G19 G0 X0 Y10 Z0\n{g} Y0 Z10 J-10 K0\n", Plane.YZ),
    ],
)
@pytest.mark.parametrize("g", ["G2", "G3"])
def test_direction_seen_from_the_positive_plane_normal(program: str, plane: Plane, g: str) -> None:
    # G2 is clockwise looking from the positive end of the plane normal: the angular momentum
    # (r x dp) points along -normal; G3 along +normal.
    b = arc_block(program.format(g=g))
    assert b.plane is plane
    n = NORMAL[plane]
    prev = b.start
    centre = None
    # Centre of the circle: all points are equidistant from it; for these programs it is 0.
    centre = (0.0, 0.0, 0.0)
    for p in b.points:
        r = [prev[i] - centre[i] for i in range(3)]
        d = [p[i] - prev[i] for i in range(3)]
        cross = (r[1] * d[2] - r[2] * d[1], r[2] * d[0] - r[0] * d[2], r[0] * d[1] - r[1] * d[0])
        dot = sum(c * m for c, m in zip(cross, n, strict=True))
        assert (dot < 0) == (g == "G2")
        prev = p


def test_g18_g2_from_minus_x_to_plus_x_passes_below() -> None:
    # G18 G2 X10 Z0 R10 from X-10 Z0: seen from +Y (Z to the right, X up) clockwise, from the
    # bottom over the left (Z-10) to the top (X10).
    b = arc_block("G18 G0 X-10 Y0 Z0\nG2 X10 Z0 R10\n")
    assert min(p[2] for p in b.points) == pytest.approx(-10.0, abs=1e-3)
    assert max(p[2] for p in b.points) <= 1e-9
    b3 = arc_block("G18 G0 X-10 Y0 Z0\nG3 X10 Z0 R10\n")
    assert max(p[2] for p in b3.points) == pytest.approx(10.0, abs=1e-3)


def test_g19_g2_from_minus_y_to_plus_y_passes_above() -> None:
    b = arc_block("G19 G0 X0 Y-10 Z0\nG2 Y10 Z0 R10\n")
    assert max(p[2] for p in b.points) == pytest.approx(10.0, abs=1e-3)


def test_ugs_g17_g18_g19_program_directions() -> None:
    blocks = motions(read_blocks(
        "F250.\nG90 G20 G17\nG00 X-1.5 Y0.\nG02 X1.5 Z0. R1.5\nG02 X-1.5 Z0. R1.5\n\n"
        "G18\nG00 X-1.5 Y0.\nG02 X1.5 Z0. R1.5\nG02 X-1.5 Z0. R1.5\n\n"
        "G19\nG00 X0. Y-1.5\nG02 Y1.5 Z0. R1.5\nG02 Y-1.5 Z0. R1.5\n", BC))  # fmt: skip
    r = 1.5 * 25.4
    arcs = [b for b in blocks if b.motion >= 2]
    assert max(p[1] for p in arcs[0].points) == pytest.approx(r, abs=1e-3)  # G17: via +Y
    assert min(p[1] for p in arcs[1].points) == pytest.approx(-r, abs=1e-3)  # and back via -Y
    assert min(p[2] for p in arcs[2].points) == pytest.approx(-r, abs=1e-3)  # G18: via -Z
    assert max(p[2] for p in arcs[4].points) == pytest.approx(r, abs=1e-3)  # G19: via +Z


def test_incremental_arc_and_absolute_centre() -> None:
    a = arc_block("G0 X10 Y0\nG3 X0 Y10 I-10 J0\n")
    b = arc_block("G0 X10 Y0\nG91 G3 X-10 Y10 I-10 J0\n")
    c = arc_block("G0 X10 Y0\nG90.1 G3 X0 Y10 I0 J0\n")
    for other in (b, c):
        assert len(other.points) == len(a.points)
        for p, q in zip(other.points, a.points, strict=True):
            assert p == pytest.approx(q, abs=1e-9)


def test_inch_arc() -> None:
    a = arc_block("G21 G0 X25.4 Y0\nG3 X0 Y25.4 I-25.4 J0\n")
    b = arc_block("G20 G0 X1 Y0\nG3 X0 Y1 I-1 J0\n")
    assert len(a.points) == len(b.points)
    for p, q in zip(a.points, b.points, strict=True):
        assert p == pytest.approx(q, abs=1e-9)


def test_radius_mismatch_is_an_error() -> None:
    # The end 0.099 mm off the circle of radius 5: beyond LinuxCNC's 0.0283 mm and 0.1 %.
    with pytest.raises(GcodeError, match="differ by") as info:
        read_blocks("G0 X0 Y0\nG2 X10 Y1 I5 J0\n", BC)
    assert info.value.line == 2 and not isinstance(info.value, UnsupportedBlockError)
    # Within the tolerance: a spiral, every point between the two radii.
    b = arc_block("G0 X0 Y0\nG2 X10 Y0.0015 I5 J0\n")
    for p in b.points:
        assert 5.0 - 1e-9 <= math.hypot(p[0] - 5, p[1]) <= math.hypot(5, 0.0015) + 1e-9


def test_radius_tolerance_is_relative_for_large_arcs() -> None:
    # 0.03 mm on a 500 mm radius is within 1e-4 relative.
    arc_block("G0 X0 Y0\nG2 X1000.03 Y0 I500 J0\n", arc_tolerance=0.01)
    with pytest.raises(GcodeError):
        arc_block("G0 X0 Y0\nG2 X1000.03 Y0 I500 J0\n", arc_tolerance=0.01,
                  relative_radius_tolerance=1e-6)  # fmt: skip


@pytest.mark.parametrize(
    ("program", "match"),
    [
        ("G0 X0 Y0\nG2 X10 Y0 R4\n", "smaller than half the chord"),
        ("G0 X0 Y0\nG2 X0 Y0 R4\n", "full circle needs I J K"),
        ("G0 X0 Y0\nG2 X10 Y0 R0\n", "non-zero"),
        ("G0 X0 Y0\nG2 X10 Y0\n", "without a centre"),
        ("G0 X0 Y0\nG2 X10 Y0 I5 R5\n", "either R or I J K"),
        ("G0 X0 Y0\nG17 G2 X10 Y0 I5 K1\n", "K word is not used"),
        ("G0 X0 Y0\nG18 G2 X10 Z0 I5 J1\n", "J word is not used"),
        ("G0 X0 Y0\nG2 X10 Y0 I0 J0\n", "radius is zero"),
        ("G0 X0 Y0\nG2 X10 Y0 I5 P1.5\n", "turns P"),
    ],
)
def test_bad_arcs_are_gcode_errors(program: str, match: str) -> None:
    with pytest.raises(GcodeError, match=match) as info:
        read_blocks(program, BC)
    assert info.value.line == 2
    assert not isinstance(info.value, UnsupportedBlockError)


def test_arcs_refused_when_linearisation_is_off() -> None:
    with pytest.raises(UnsupportedBlockError, match="--arc-tolerance") as info:
        read_blocks("G0 X0 Y0\nG2 X10 Y0 I5 J0\n", BC, linearise_arcs=False)
    assert info.value.line == 2


def test_segments_for_tolerance() -> None:
    assert segments_for_tolerance(10.0, math.pi / 2, 10.0) == 1
    assert segments_for_tolerance(10.0, 2 * math.pi, 100.0) == 2  # at most half a turn per chord
    for r, tol in [(1.0, 1e-3), (50.0, 1e-3), (5.0, 0.1)]:
        n = segments_for_tolerance(r, math.pi, tol)
        assert r * (1 - math.cos(math.pi / n / 2)) <= tol + 1e-15
        assert r * (1 - math.cos(math.pi / (n - 1) / 2)) > tol


def test_linearise_arc_direct_call() -> None:
    pts = linearise_arc((1.0, 0.0, 0.0), (0.0, 1.0, 2.0), (0.0, 0.0), (0, 1), False, 1e-3)
    assert pts[-1] == (0.0, 1.0, 2.0)
    assert all(math.hypot(p[0], p[1]) == pytest.approx(1.0) for p in pts)
    assert arc_centre_from_radius((0.0, 0.0), (2.0, 0.0), 1.0, True) == pytest.approx((1.0, 0.0))
    with pytest.raises(GcodeError):
        linearise_arc((1.0, 0.0), (0.0, 1.0), (0.0, 0.0), (0, 1), False, 1e-12)  # too many
