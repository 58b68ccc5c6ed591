"""Geometric errors of machine tools (ISO 230-1): catalogue, error motions, error sets, files.

The core works in SI units ([m], [rad]); error files state their own units (default µm, µrad) and
are converted when read and written.
"""

from machtool.errors.catalogue import (
    AXES,
    COMPONENTS,
    LINEAR_AXES,
    ROTARY_AXES,
    ErrorKind,
    ErrorParameter,
    is_rotary_axis,
    link_error_names,
    motion_error_names,
    name_forms,
    parse_error_name,
)
from machtool.errors.errorset import ErrorSet, InvalidErrorSetError
from machtool.errors.io import (
    dump_error_file,
    dumps_error_yaml,
    load_error_file,
    loads_error_yaml,
)
from machtool.errors.motions import (
    TWO_PI,
    ErrorMotion,
    InvalidErrorMotionError,
    PolynomialMotion,
    TableMotion,
)

__all__ = [
    "AXES",
    "COMPONENTS",
    "LINEAR_AXES",
    "ROTARY_AXES",
    "TWO_PI",
    "ErrorKind",
    "ErrorMotion",
    "ErrorParameter",
    "ErrorSet",
    "InvalidErrorMotionError",
    "InvalidErrorSetError",
    "PolynomialMotion",
    "TableMotion",
    "dump_error_file",
    "dumps_error_yaml",
    "is_rotary_axis",
    "link_error_names",
    "load_error_file",
    "loads_error_yaml",
    "motion_error_names",
    "name_forms",
    "parse_error_name",
]
