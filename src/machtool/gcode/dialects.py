"""G-code dialects and how to guess one from the first lines of a program.

The dialects differ, for the purposes of machtool, in what a semicolon means:

- ISO / RS-274NGC (LinuxCNC, GRBL, most CAM posts): ``;`` opens a comment that runs to the end of
  the line.
- FANUC (and Haas, which follows it): ``;`` is the end-of-block character (EOB, as typed on the
  control's screen). Anything after it on the same line, typically a ``( … )`` comment, is kept as a
  comment; code after it (a second block on the same line) is refused as unsupported.

Everything else (comments in parentheses, words, numbers) is read the same way in every dialect.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from enum import Enum
from itertools import islice

__all__ = ["Dialect", "guess_dialect"]


class Dialect(Enum):
    """G-code dialect of a program.

    Attributes:
        AUTO: Guess from the first lines (:func:`guess_dialect`).
        ISO: RS-274 / ISO 6983: ``;`` starts a comment to the end of the line.
        LINUXCNC: As ISO (LinuxCNC's RS-274NGC).
        GRBL: As ISO (GRBL firmware).
        FANUC: ``;`` is the end-of-block character; the rest of the line is a comment.
    """

    AUTO = "auto"
    ISO = "iso"
    LINUXCNC = "linuxcnc"
    GRBL = "grbl"
    FANUC = "fanuc"

    @property
    def semicolon_ends_block(self) -> bool:
        """Whether ``;`` is an end-of-block character (FANUC) rather than a comment start."""
        return self is Dialect.FANUC


_PAREN_COMMENT = re.compile(r"\([^)]*\)")
_LINUXCNC_HINT = re.compile(r"^\s*o\s*(?:<|\d+\s*[a-z])|#<|^\s*m4(?:28|29)\b", re.IGNORECASE)
_GRBL_HINT = re.compile(r"^\s*\$")


def guess_dialect(lines: Iterable[str], *, max_lines: int = 200) -> Dialect:
    """Guess the dialect of a program from its first lines.

    A line whose ``;`` (outside parentheses) is followed by nothing but whitespace, ``( … )``
    comments and further ``;`` votes FANUC (``G20 (Inches);``, ``M30;``); a line with other text
    after ``;`` votes ISO (``M428 ;TCP:xyzbc``, ``F5.; slow feed rate``). The result is FANUC when
    there are FANUC votes and no ISO vote; otherwise LINUXCNC when LinuxCNC constructs are seen
    (``o<name>``, ``o100 while``, ``#<name>``, ``M428``), GRBL when a ``$`` line is seen, and ISO
    otherwise. The guess never changes how axis words are read; it only decides what ``;`` means.

    Args:
        lines: Source lines (with or without line endings).
        max_lines: How many lines to look at.

    Returns:
        The guessed dialect (never :attr:`Dialect.AUTO`).
    """
    fanuc_votes = 0
    iso_votes = 0
    linuxcnc = False
    grbl = False
    for line in islice(lines, max_lines):
        text = line.rstrip("\r\n")
        if not linuxcnc and _LINUXCNC_HINT.search(text):
            linuxcnc = True
        if not grbl and _GRBL_HINT.match(text):
            grbl = True
        code = _PAREN_COMMENT.sub(" ", text)
        semi = code.find(";")
        if semi < 0:
            continue
        after = code[semi + 1 :].replace(";", " ").strip()
        if after:
            iso_votes += 1
        else:
            fanuc_votes += 1
    if fanuc_votes and not iso_votes:
        return Dialect.FANUC
    if linuxcnc:
        return Dialect.LINUXCNC
    if grbl:
        return Dialect.GRBL
    return Dialect.ISO
