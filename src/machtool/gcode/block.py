"""One source line of a G-code program, as read by :class:`~machtool.gcode.ProgramReader`."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from machtool.gcode.modal import FeedMode, ModalState, Motion, Plane

__all__ = ["Block", "BlockKind"]


class BlockKind(Enum):
    """What the writer must do with a block.

    Attributes:
        COPY: The block moves nothing; write it back byte for byte.
        MOTION: The block moves at least one axis; its end point (and intermediate points) may be
            rewritten.
        UNKNOWN: The block is written back byte for byte and not compensated: it uses an
            unsupported feature and was passed through because ``passthrough_unknown`` was set,
            or it is one the reader always passes through (a G28/G30 reference return, a block
            delete ``/`` that moves). :attr:`Block.reason` says which. Its effect on the axis
            positions is not known (the reader keeps the prior positions, except for the axes
            in :attr:`Block.unknown_axes`).
    """

    COPY = "copy"
    MOTION = "motion"
    UNKNOWN = "unknown"


@dataclass(slots=True)
class Block:
    """One source line (one block) of a program.

    The modal settings in effect (``feed_mode``, ``inch``, ``incremental``, ``tool``,
    ``work_offset``, ``tcp``, ``plane``) are read-only properties of the shared :attr:`state`
    snapshot, so that blocks stay cheap.

    Attributes:
        line: 1-based source line number.
        raw: Exact source text including its line ending (written back byte for byte).
        kind: :class:`BlockKind`.
        reason: Why the block is :attr:`BlockKind.UNKNOWN`, else ``None``.
        motion: :class:`~machtool.gcode.Motion` (0 rapid, 1 linear, 2/3 arc) of a MOTION block,
            else ``None``.
        start: Absolute axis values before the block [mm, deg], in machine axis order.
        points: Absolute targets [mm, deg], in machine axis order: one point (the end) for a
            linear move; the linearised points (end last, all on the arc within the chord
            tolerance) for an arc; empty for COPY and UNKNOWN blocks.
        feed: F in effect: [mm/min] under G94 ([mm/rev] under G95), converted from inches under
            G20; under G93 the inverse-time number [1/min] as written. ``None`` if never set.
        state: The modal settings in effect for this block.
        unknown_axes: Axis letters whose position is unknown after this block, as at the start of
            the program (a G28/G30 reference return moves them to a position the program does
            not state): the reader sets them to their initial values, and a compensator must
            treat the pose as unknown until the program commands them again in absolute mode.
            Empty for every other block.
    """

    line: int
    raw: str
    kind: BlockKind
    reason: str | None
    motion: Motion | None
    start: tuple[float, ...]
    points: tuple[tuple[float, ...], ...]
    feed: float | None
    state: ModalState
    # Lexed words for the writer: either single-space separated tokens ("X12.5") ...
    _toks: list[str] | None = field(default=None, repr=False, compare=False)
    # ... or [sep0, word1, sep1, ..., wordN, sepN] (words hold letter, spacing and number).
    _segs: list[str] | None = field(default=None, repr=False, compare=False)
    # Motion mode the line itself sets when copied verbatim (stated G0..G3), else None.
    _mword: int | None = field(default=None, repr=False, compare=False)
    # Shape plan of a fast line (see runs.Shape), shared by lines of the same word letters.
    _plan: Any = field(default=None, repr=False, compare=False)
    unknown_axes: tuple[str, ...] = ()

    @property
    def letters(self) -> tuple[str, ...]:
        """Upper-case letters of the block's words, in order (comments excluded)."""
        words = self._toks if self._toks is not None else (self._segs or [])[1::2]
        return tuple(w[:1].upper() for w in words)

    @property
    def end(self) -> tuple[float, ...]:
        """Absolute axis values after the block [mm, deg] (``start`` if it moves nothing)."""
        return self.points[-1] if self.points else self.start

    @property
    def text(self) -> str:
        """The source line without its line ending."""
        return self.raw.rstrip("\r\n")

    @property
    def feed_mode(self) -> FeedMode:
        """G93 / G94 / G95 in effect."""
        return self.state.feed_mode

    @property
    def inch(self) -> bool:
        """G20 in effect."""
        return self.state.inch

    @property
    def incremental(self) -> bool:
        """G91 in effect."""
        return self.state.incremental

    @property
    def tool(self) -> int | None:
        """H number of the active tool-length offset, ``None`` under G49 or if never set."""
        return self.state.tool

    @property
    def work_offset(self) -> int | None:
        """54..59 in effect, 53 for a G53 block, ``None`` if none was stated."""
        return self.state.work_offset

    @property
    def tcp(self) -> bool:
        """A tool-centre-point mode is active."""
        return self.state.tcp

    @property
    def plane(self) -> Plane:
        """G17 / G18 / G19 in effect."""
        return self.state.plane
