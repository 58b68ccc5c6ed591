"""``machtool error``, ``machtool jacobian`` and ``machtool urdf``."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

import numpy as np

from machtool.cli.common import (
    add_machine_arguments,
    axes_to_program_units,
    load_machine,
    parse_axis_words,
    twist_dict,
)
from machtool.errors.catalogue import parse_error_name
from machtool.machine import Machine
from machtool.units import MM_PER_M
from machtool.volumetric import TWIST_NAMES

#: Twist rows are lengths (EXV..EZV) then angles (EAV..ECV).
_ROW_IS_LENGTH = np.array([True, True, True, False, False, False])


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the kinematics commands."""
    for name, helper, function in (
        ("error", "volumetric error twist at axis positions (µm, µrad)", run_error),
        ("jacobian", "axis Jacobian and error sensitivity at axis positions (mm, rad)",
         run_jacobian),
    ):
        parser = subparsers.add_parser(name, help=helper, description=helper)
        add_machine_arguments(parser)
        parser.add_argument("--at", action="append", required=True, metavar="WORDS",
                            help='axis words in mm and degrees, e.g. "X60 Y-15 Z20 B90 C0" '
                                 "(repeatable; omitted axes are 0)")
        parser.add_argument("--json", action="store_true", help="print JSON")
        parser.set_defaults(run=function)
    parser = subparsers.add_parser("urdf", help="print the URDF with the errors injected",
                                   description="Print the actual machine's URDF: link errors "
                                   "as fixed joints in front of each axis joint.")
    add_machine_arguments(parser)
    parser.add_argument("--motion-at", metavar="WORDS",
                        help="freeze the error motions at these axis positions (mm, degrees)")
    parser.set_defaults(run=run_urdf)


def _points(machine: Machine, words: Sequence[str]) -> list[np.ndarray]:
    rotary = list(machine.rotary)
    return [parse_axis_words(w, machine.axis_names, rotary) for w in words]


def _axes_dict(machine: Machine, q: np.ndarray) -> dict[str, float]:
    values = axes_to_program_units(q, machine.rotary)
    return {name: float(v) for name, v in zip(machine.axis_names, values, strict=True)}


def run_error(args: argparse.Namespace) -> int:
    """Volumetric error twist (SPEC §4) at each ``--at``."""
    machine = load_machine(args)
    points = _points(machine, args.at)
    Q = np.array(points)
    exact = machine.twists(Q)
    small = machine.twists(Q, small_angle=True)
    report = {
        "units": {"length": "um", "angle": "urad"},
        "points": [{"axes": _axes_dict(machine, q), "twist": twist_dict(t),
                    "twist_small_angle": twist_dict(s)}
                   for q, t, s in zip(Q, exact, small, strict=True)],
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    header = "  ".join(f"{n:>10}" for n in TWIST_NAMES)
    print(f"volumetric error twist of {machine.description.file} (µm, µrad), exact Eq. 3-11")
    print(f"{'axes (mm, deg)':<40}{header}")
    for point in report["points"]:
        axes = " ".join(f"{k}{v:g}" for k, v in point["axes"].items())
        values = "  ".join(f"{point['twist'][n]:10.3f}" for n in TWIST_NAMES)
        print(f"{axes:<40}{values}")
    return 0


def jacobian_to_mm(J: np.ndarray, column_is_length: np.ndarray) -> np.ndarray:
    """Convert a twist Jacobian from SI to mm and rad.

    Args:
        J: ∂τv/∂(something), rows [m, m, m, rad, rad, rad], columns per [m] or [rad].
        column_is_length: Which columns are per length.

    Returns:
        The same derivatives with lengths in mm (lever arms in mm, as thesis Table 4-2).
    """
    row = np.where(_ROW_IS_LENGTH, MM_PER_M, 1.0)[:, None]
    column = np.where(column_is_length, MM_PER_M, 1.0)[None, :]
    return J * row / column


def run_jacobian(args: argparse.Namespace) -> int:
    """Axis Jacobian (SPEC §5) and sensitivity (Eq. 4-2) at each ``--at``."""
    machine = load_machine(args)
    points = _points(machine, args.at)
    Q = np.array(points)
    _, jacobians = machine.twists_and_jacobians(Q)
    names = machine.link_error_names
    sensitivities = machine.sensitivities(Q, names)
    name_is_length = np.array([parse_error_name(n).quantity == "length" for n in names])
    results = []
    for q, J, S in zip(Q, jacobians, sensitivities, strict=True):
        results.append({
            "at": _axes_dict(machine, q),
            "units": {"length": "mm", "angle": "rad"},
            "axes": list(machine.axis_names),
            "axis_jacobian": jacobian_to_mm(J, ~machine.rotary).tolist(),
            "rows": list(TWIST_NAMES),
            "sensitivity": {"columns": list(names),
                            "rows": jacobian_to_mm(S, name_is_length).tolist()},
        })
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else {"points": results}, indent=2))
        return 0
    for result in results:
        axes = " ".join(f"{k}{v:g}" for k, v in result["at"].items())
        print(f"axis Jacobian ∂τv/∂q at {axes} (mm, rad)")
        print("      " + "".join(f"{a:>12}" for a in result["axes"]))
        for name, row in zip(TWIST_NAMES, result["axis_jacobian"], strict=True):
            print(f"{name:<6}" + "".join(f"{v:12.6f}" for v in row))
        print("sensitivity ∂τv/∂Ep (mm/mm, mm/rad, rad/mm, rad/rad); columns with a nonzero entry:")
        rows = np.array(result["sensitivity"]["rows"])
        used = [i for i in range(rows.shape[1]) if np.any(np.abs(rows[:, i]) > 1e-12)]
        print("      " + "".join(f"{names[i]:>10}" for i in used))
        for name, row in zip(TWIST_NAMES, rows, strict=True):
            print(f"{name:<6}" + "".join(f"{row[i]:10.4f}" for i in used))
        print()
    return 0


def run_urdf(args: argparse.Namespace) -> int:
    """Print the injected URDF."""
    machine = load_machine(args)
    motion_at = None
    if args.motion_at:
        q = parse_axis_words(args.motion_at, machine.axis_names, list(machine.rotary))
        motion_at = dict(zip(machine.axis_names, q, strict=True))
    print(machine.injected_urdf(motion_at))
    return 0
