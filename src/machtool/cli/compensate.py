"""``machtool compensate`` and ``machtool verify``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from machtool.cli.common import add_machine_arguments, load_errors, twist_dict, xacro_arguments
from machtool.ephemeral import (
    EphemeralOptions,
    MachineSet,
    ProgramFrame,
    compensate_program,
)
from machtool.exceptions import MachtoolError
from machtool.gcode import Dialect, ReaderOptions, WriterOptions
from machtool.machine import load_machine_description
from machtool.units import UM_PER_M, URAD_PER_RAD
from machtool.verify import verify_program
from machtool.volumetric import TWIST_NAMES


class ToolTableError(MachtoolError):
    """A tool-table file is invalid (attributes: file, reason)."""

    def __init__(self, file: str, reason: str) -> None:
        self.file = file
        self.reason = reason
        super().__init__(f"{file}: {reason} (valid: a YAML mapping of H numbers to tool "
                         "lengths in mm, e.g. '5: 157.3')")


def load_tool_table(path: str | None) -> dict[int, float]:
    """H number → tool length [mm] from a YAML file (``{5: 157.3, 7: 120.0}``)."""
    if path is None:
        return {}
    try:
        with open(path, encoding="utf-8") as stream:
            data = yaml.safe_load(stream)
    except OSError as error:
        raise ToolTableError(path, f"cannot read: {error.strerror}") from error
    except yaml.YAMLError as error:
        raise ToolTableError(path, f"not YAML: {error}") from error
    if not isinstance(data, dict):
        raise ToolTableError(path, "not a mapping")
    table = {}
    for key, value in data.items():
        try:
            number, length = int(key), float(value)
        except (TypeError, ValueError):
            raise ToolTableError(path, f"entry {key!r}: {value!r} is not H: mm") from None
        if not np.isfinite(length) or length < 0:
            raise ToolTableError(path, f"entry {key!r}: length {value!r} must be finite, >= 0")
        table[number] = length
    return table


def _add_program_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tool-table", metavar="FILE",
                        help="YAML mapping of G43 H numbers to tool lengths [mm]")
    parser.add_argument("--dialect", choices=[d.name.lower() for d in Dialect], default="auto",
                        help="';' starts a comment (iso/linuxcnc) or ends a block (fanuc); "
                             "default: guessed from the program")
    parser.add_argument("--program-frame", choices=[f.value for f in ProgramFrame],
                        default="axes",
                        help="axes: X Y Z are machine axis values (default); tcp: X Y Z are the "
                             "tool tip in the workpiece frame (TCP-mode programs, G43.4/M128)")
    parser.add_argument("--passthrough-unknown", action="store_true",
                        help="copy blocks that cannot be interpreted (macros, cycles...) "
                             "unchanged instead of refusing the program")
    parser.add_argument("--length-decimals", type=int, default=4, metavar="N",
                        help="decimals of mm values written (default 4, the control's "
                             "resolution; inch values get one more)")
    parser.add_argument("--angle-decimals", type=int, default=5, metavar="N",
                        help="decimals of degree values written (default 5)")
    parser.add_argument("--arc-tolerance", type=float, default=0.001, metavar="MM",
                        help="chord tolerance for linearising G2/G3 arcs [mm] (default 0.001; "
                             "0 refuses arcs)")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the compensate and verify commands."""
    parser = subparsers.add_parser(
        "compensate", help="write the compensated (ephemeral) G-code of a program",
        description="Compensate every motion block of a G-code program for the machine's "
                    "geometric errors (regular Gauss-Newton compensation, Givi 2015 ch. 3).")
    add_machine_arguments(parser)
    parser.add_argument("--gcode", metavar="FILE",
                        help="program to compensate (default: the machine's example program)")
    parser.add_argument("-o", "--output", metavar="FILE",
                        help="output program (default: <program stem>.comp.nc in the current "
                             "directory)")
    parser.add_argument("--max-segment", type=float, default=8.0, metavar="MM",
                        help="split feed moves longer than this [mm] (default 8, as the thesis)")
    parser.add_argument("--max-correction", type=float, default=1.0, metavar="MM",
                        help="largest allowed linear correction [mm] (default 1)")
    parser.add_argument("--max-correction-angle", type=float, default=0.1, metavar="DEG",
                        help="largest allowed rotary correction [deg] (default 0.1)")
    parser.add_argument("--marker", default="(machtool: inserted)",
                        help="comment written on inserted lines")
    parser.add_argument("--report", metavar="FILE.json", help="write a per-point JSON report")
    parser.add_argument("--quiet", action="store_true", help="no summary, no progress bar")
    _add_program_options(parser)
    parser.set_defaults(run=run_compensate)

    parser = subparsers.add_parser(
        "verify", help="re-simulate a compensated program against its original",
        description="Residual volumetric error of every point of a compensated program, on the "
                    "actual machine, relative to the original program's cutter locations.")
    add_machine_arguments(parser)
    parser.add_argument("--original", required=True, metavar="FILE")
    parser.add_argument("--compensated", required=True, metavar="FILE")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--all", action="store_true", help="print every point, not only the "
                        "worst ones")
    _add_program_options(parser)
    parser.set_defaults(run=run_verify)


def _options(args: argparse.Namespace, **extra) -> EphemeralOptions:
    reader = ReaderOptions(
        dialect=Dialect[args.dialect.upper()],
        arc_tolerance=args.arc_tolerance if args.arc_tolerance > 0 else 0.001,
        linearise_arcs=args.arc_tolerance > 0,
        passthrough_unknown=args.passthrough_unknown,
        allow_tcp=args.program_frame == "tcp")
    extra.setdefault("writer", WriterOptions(length_decimals=args.length_decimals,
                                             inch_decimals=args.length_decimals + 1,
                                             angle_decimals=args.angle_decimals))
    return EphemeralOptions(
        program_frame=ProgramFrame(args.program_frame), tool_length=args.tool_length,
        tool_table=load_tool_table(args.tool_table), reader=reader, **extra)


def _machines(args: argparse.Namespace) -> MachineSet:
    name = args.machine_option or args.machine
    xacro_args = xacro_arguments(args)
    description = load_machine_description(name, xacro_args=xacro_args)
    errors = load_errors(args.errors, description.default_errors)
    return MachineSet(name, errors, xacro_args)


def run_compensate(args: argparse.Namespace) -> int:
    """Compensate a program and print the summary."""
    machines = _machines(args)
    description = machines.description
    program = args.gcode or description.default_program
    if program is None:
        raise MachtoolError(f"{description.file} names no example program: give --gcode FILE")
    program = Path(program)
    output = Path(args.output) if args.output else Path.cwd() / f"{program.stem}.comp.nc"
    if args.max_segment < 0:
        raise MachtoolError(f"--max-segment {args.max_segment}: must be >= 0 (0: no splitting)")
    options = _options(
        args, max_segment=args.max_segment, max_correction_length=args.max_correction,
        max_correction_angle=args.max_correction_angle,
        writer=WriterOptions(marker=args.marker, length_decimals=args.length_decimals,
                             inch_decimals=args.length_decimals + 1,
                             angle_decimals=args.angle_decimals))
    summary = compensate_program(machines, program, output, options, report=args.report,
                                 progress=not args.quiet)
    if not args.quiet:
        s = summary.as_dict()
        before, after = s["max_error_before"], s["max_error_after"]
        print(f"machtool compensate: {program} -> {output}")
        print(f"  machine         {description.file} ({' '.join(description.axis_names)}), "
              f"program frame {options.program_frame.value}")
        print(f"  blocks read     {summary.blocks} ({summary.motion_blocks} move axes, "
              f"{len(summary.passthrough)} passed through uncompensated)")
        print(f"  points          {summary.points} compensated, {summary.inserted} inserted "
              f"along long moves, {summary.arc_points} arc chord points")
        print(f"  max |error|     before {before['length']:.3f} µm, {before['angle']:.3f} µrad")
        print(f"                  after  {after['length']:.6f} µm, {after['angle']:.3f} µrad "
              "(the angular part that remains is the rotation the rotary axes cannot produce)")
        print(f"  iterations      max {summary.max_iterations}, mean "
              f"{summary.mean_iterations:.2f}, unconverged {summary.unconverged}")
        print(f"  time            {summary.seconds:.3f} s")
        for line, reason in summary.passthrough[:10]:
            print(f"  uncompensated   line {line}: {reason}")
    return 0


def run_verify(args: argparse.Namespace) -> int:
    """Print the residual twist per point and the worst."""
    machines = _machines(args)
    result = verify_program(machines, args.original, args.compensated, _options(args))
    scale = np.array([UM_PER_M] * 3 + [URAD_PER_RAD] * 3)
    rows = []
    for k in range(len(result.lines)):
        rows.append({
            "line": int(result.lines[k]), "original_line": int(result.original_lines[k]),
            "inserted": bool(result.inserted[k]), "unchanged": bool(result.unchanged[k]),
            "before": twist_dict(result.before[k]),
            "residual": twist_dict(result.residual[k]),
            "compensable": twist_dict(result.compensable[k]),
            "uncompensable": twist_dict(result.uncompensable[k]),
            "beyond_resolution": twist_dict(result.beyond_resolution[k]),
        })
    comp = result.compensable * scale
    changed = ~result.unchanged
    worst_length = float(np.max(np.linalg.norm(comp[changed, :3], axis=1), initial=0.0))
    worst_angle = float(np.max(np.linalg.norm(comp[changed, 3:], axis=1), initial=0.0))
    unc = float(np.max(np.linalg.norm(result.uncompensable[changed, 3:], axis=1),
                       initial=0.0)) * URAD_PER_RAD
    far = result.beyond_resolution * scale
    beyond_length = float(np.max(np.linalg.norm(far[changed, :3], axis=1), initial=0.0))
    beyond_angle = float(np.max(np.linalg.norm(far[changed, 3:], axis=1), initial=0.0))
    document = {"units": {"length": "um", "angle": "urad"}, "points": rows,
                "unchanged_points": int(np.count_nonzero(result.unchanged)),
                "worst": {"compensable_length": worst_length, "compensable_angle": worst_angle,
                          "beyond_resolution_length": beyond_length,
                          "beyond_resolution_angle": beyond_angle,
                          "uncompensable_angle": unc,
                          "line": rows[result.worst]["line"] if result.worst >= 0 else None}}
    if args.json:
        json.dump(document, sys.stdout, indent=1)
        print()
        return 0
    print(f"machtool verify: {args.compensated} against {args.original}: {len(rows)} points")
    header = "  ".join(f"{n:>9}" for n in TWIST_NAMES)
    print(f"{'line':>7} {'orig':>7} {'ins':>3}  residual (µm, µrad): {header}  compensable")
    order = range(len(rows)) if args.all else sorted(
        np.flatnonzero(changed), key=lambda k: -np.linalg.norm(result.compensable[k]))[:10]
    for k in order:
        r = rows[k]
        values = "  ".join(f"{r['residual'][n]:9.4f}" for n in TWIST_NAMES)
        norm = np.linalg.norm(comp[k])
        print(f"{r['line']:>7} {r['original_line']:>7} {'*' if r['inserted'] else '':>3}  "
              f"{'':21}{values}  {norm:.2e}")
    print(f"worst compensable residual: {worst_length:.2e} µm, {worst_angle:.2e} µrad over "
          f"{int(np.count_nonzero(changed))} compensated points; largest uncompensable rotation "
          f"(normal to both rotary axes): {unc:.3f} µrad")
    print(f"beyond the written resolution ({args.length_decimals} mm / {args.angle_decimals} "
          f"degree decimals): {beyond_length:.2e} µm, {beyond_angle:.2e} µrad")
    if np.any(result.unchanged):
        print(f"{int(np.count_nonzero(result.unchanged))} points are the original's unchanged "
              "(not compensated); their residual is the full error")
    return 0


__all__ = ["load_tool_table", "register", "run_compensate", "run_verify"]
