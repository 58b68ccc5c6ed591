"""The ``machtool`` command."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from machtool import __version__
from machtool.exceptions import MachtoolError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from machtool.cli import compensate, kinematics

    parser = argparse.ArgumentParser(
        prog="machtool",
        description="Volumetric error prediction and compensation of five-axis machine tools.")
    parser.add_argument("--version", action="version", version=f"machtool {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True)
    kinematics.register(subparsers)
    compensate.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a MachtoolError)."""
    logging.basicConfig(level=logging.WARNING, format="machtool: %(levelname)s: %(message)s")
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except MachtoolError as error:
        print(f"machtool: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
