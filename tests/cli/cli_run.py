"""Running the ``machtool`` command inside a test (shared by the CLI test modules)."""

from __future__ import annotations

from machtool.cli.main import main


def run(capsys, argv: list[str]) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``machtool argv``; argparse's SystemExit is a status."""
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse
        code = int(exit_.code)
    out, err = capsys.readouterr()
    return code, out, err
