"""Shared helpers of the machtool.gcode tests (imported by the test modules): the corpus
(``tests/data/corpus``, see ``tests/corpus_paths.py``) and small program builders."""

from __future__ import annotations

import io
from collections.abc import Sequence

from corpus_paths import CORPUS, require
from machtool.gcode import Block, BlockKind, ProgramReader, ProgramWriter, ReaderOptions

BC = ("X", "Y", "Z", "B", "C")
AC = ("X", "Y", "Z", "A", "C")
AB = ("X", "Y", "Z", "A", "B")

#: Machine axes per corpus file: B/C programs and three-axis programs X Y Z B C, A/C programs
#: (and the A-only pipe program) X Y Z A C, the A/B program X Y Z A B.
CORPUS_AXES = {
    "camotics__vcarve.ngc": BC,
    "cncjs__spaces.gcode": BC,
    "cncsprayer__7997A.NC": BC,
    "cncsprayer__fusion-inch.nc": BC,
    "donpayne__gauge_tool_o1011.cnc": BC,
    "donpayne__gauge_tool_o1012.cnc": BC,
    "donpayne__turners_cube_o3001.cnc": BC,
    "haasedu__4x3 block - o78244.nc": BC,
    "haasedu__stepblock-steps-o78241.nc": BC,
    "linuxcnc__5axisgui.ngc": BC,
    "linuxcnc__boat-xyzbc.ngc": BC,
    "linuxcnc__impeller-7bl-xyzac.ngc": AC,
    "linuxcnc__incremental_repetition_g533.ngc": BC,
    "linuxcnc__metric_pipe.ngc": AC,
    "linuxcnc__test-xyzbc.ngc": BC,
    "linuxcnc__tort-sam-mach3.ngc": BC,
    "linuxcnc__xyzab-tdr-demo.ngc": AB,
    "linuxcnc__xyzac_switchkins_test_2.ngc": AC,
    "pygcode__Clamp.nc": BC,
    "pygcode__Mach3 write.tap": BC,
    "pygcode__plug6a.tap": BC,
    "pygcode__random-sample-1.gcode": BC,
    "ugs__arc_rword_test.gcode": BC,
    "ugs__g17-g18-g19.gcode": BC,
    "ugs__no_spaces.gcode": BC,
}


def corpus_text(name: str) -> str:
    """A corpus file as text, every byte kept (CRLF, control bytes, UTF-8); a missing file
    fails the test (the corpus is part of the repository, it is never skipped)."""
    with open(require(CORPUS / name), encoding="utf-8", errors="surrogateescape", newline="") as f:
        return f.read()


def read_blocks(
    text: str | Sequence[str], axes: Sequence[str] = BC, **options: object
) -> list[Block]:
    """All blocks of a program given as text."""
    return list(ProgramReader(text, axes=axes, options=ReaderOptions(**options)).blocks())


def motions(blocks: Sequence[Block]) -> list[Block]:
    """The MOTION blocks."""
    return [b for b in blocks if b.kind is BlockKind.MOTION]


def write_blocks(blocks: Sequence[Block], axes: Sequence[str] = BC, **writer_kw: object) -> str:
    """Write blocks back with zero corrections."""
    out = io.StringIO(newline="")
    writer = ProgramWriter(out, axes=axes, **writer_kw)
    for b in blocks:
        if b.kind is BlockKind.MOTION:
            writer.motion(b, b.points)
        else:
            writer.copy(b)
    return out.getvalue()
