#!/usr/bin/env python3
"""Compensate a G-code program: the same as ``machtool compensate``.

    python scripts/compensate.py --urdf hu40t.xacro

compensates the bundled slot program of Givi 2015 Table 3-3 (machines/hu40t/slot.nc) with the
bundled first error set (machines/hu40t/errors-first.yaml) and writes slot.comp.nc here.
"""

import sys

from machtool.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["compensate", *sys.argv[1:]]))
