"""Shared pieces of the command line: loading a machine and its errors, axis words, units."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from machtool.errors.errorset import ErrorSet
from machtool.errors.io import load_error_file
from machtool.exceptions import AxisValueError, GcodeError, MachtoolError
from machtool.gcode import lex_line
from machtool.machine import Machine, load_machine_description
from machtool.units import DEG_PER_RAD, MM_PER_M, UM_PER_M, URAD_PER_RAD
from machtool.volumetric import TWIST_NAMES


def add_machine_arguments(parser: argparse.ArgumentParser) -> None:
    """The machine, its error file and the tool length."""
    parser.add_argument("machine", nargs="?", default="hu40t",
                        help="machine file: path, or name/stem in machines/ (default: hu40t)")
    parser.add_argument("--urdf", dest="machine_option", metavar="MACHINE",
                        help="same as the positional MACHINE")
    parser.add_argument("--errors", metavar="FILE",
                        help="error-parameter YAML file (default: the machine's default_errors; "
                             "'none' for the error-free machine)")
    parser.add_argument("--tool-length", type=float, metavar="MM",
                        help="tool length [mm] (default: the machine file's)")
    parser.add_argument("--xacro-arg", dest="xacro_args", action="append", default=None,
                        metavar="NAME=VALUE",
                        help="a xacro argument of the machine file, e.g. "
                             "conventional_directions=true or z_offset=20 [mm] (repeatable)")


def xacro_arguments(args: argparse.Namespace) -> dict[str, str]:
    """``--xacro-arg NAME=VALUE`` options as a mapping.

    Raises:
        MachtoolError: For an option without ``=``, an empty name, or a name given twice.
    """
    mapping: dict[str, str] = {}
    for item in args.xacro_args or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise MachtoolError(f"--xacro-arg {item!r}: expected NAME=VALUE, e.g. "
                                "conventional_directions=true")
        if name in mapping:
            raise MachtoolError(f"--xacro-arg {name} given twice")
        mapping[name] = value.strip()
    return mapping


def load_machine(args: argparse.Namespace) -> Machine:
    """Machine and errors from parsed arguments."""
    name = args.machine_option or args.machine
    tool_length = None if args.tool_length is None else args.tool_length / MM_PER_M
    description = load_machine_description(name, tool_length=tool_length,
                                           xacro_args=xacro_arguments(args))
    return Machine(description, load_errors(args.errors, description.default_errors))


def load_errors(option: str | None, default: Path | None) -> ErrorSet:
    """The error set named on the command line, the machine's default, or zero."""
    if option is not None and option.lower() == "none":
        return ErrorSet.zero()
    if option is not None:
        return load_error_file(option)
    if default is not None and default.is_file():
        return load_error_file(default)
    return ErrorSet.zero()


def parse_axis_words(text: str, axis_names: Sequence[str], rotary: Sequence[bool]
                     ) -> np.ndarray:
    """Axis values from G-code words, e.g. ``"X60 Y-15 Z20 B90 C0"``, read by the G-code lexer.

    Args:
        text: Words in mm and degrees; omitted axes are 0.
        axis_names: The machine's axis letters.
        rotary: Which of them are rotary.

    Returns:
        Axis values [m, rad] in machine order.

    Raises:
        AxisValueError: For text that is not axis words of this machine.
    """
    try:
        lexed = lex_line(text.strip())
    except GcodeError as error:
        raise AxisValueError(text, f"{error.reason}; expected words like 'X60 B90' for axes "
                             f"{' '.join(axis_names)}") from error
    values = np.zeros(len(axis_names))
    seen: set[str] = set()
    for letter, number in zip(lexed.letters, lexed.numbers, strict=True):
        if letter not in axis_names:
            raise AxisValueError(text, f"no axis {letter} (axes: {' '.join(axis_names)})")
        if letter in seen:
            raise AxisValueError(text, f"axis {letter} given twice")
        try:
            value = float(number.replace(" ", ""))
        except ValueError:
            raise AxisValueError(text, f"{letter}{number} is not a number") from None
        if not math.isfinite(value):
            raise AxisValueError(text, f"{letter} is not finite")
        seen.add(letter)
        k = list(axis_names).index(letter)
        values[k] = value / (DEG_PER_RAD if rotary[k] else MM_PER_M)
    return values


def twist_dict(twist: np.ndarray) -> dict[str, float]:
    """A twist [m, rad] as ``{"EXV": µm, …, "ECV": µrad}``."""
    scale = np.array([UM_PER_M] * 3 + [URAD_PER_RAD] * 3)
    return {name: float(v) for name, v in zip(TWIST_NAMES, np.asarray(twist) * scale,
                                              strict=True)}


def axes_to_program_units(q: np.ndarray, rotary: Sequence[bool]) -> np.ndarray:
    """Axis values [m, rad] → [mm, deg]."""
    return np.where(rotary, np.asarray(q) * DEG_PER_RAD, np.asarray(q) * MM_PER_M)
