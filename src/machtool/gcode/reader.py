"""ProgramReader: G-code source lines → :class:`~machtool.gcode.Block` objects, streaming.

Reading semantics (RS-274 / ISO 6983, Fanuc-like and LinuxCNC-like programs):

- Within a block the modes it sets (G90/G91, G20/G21, G93/G94/G95, G17/G18/G19, G54..G59,
  G43/G49, F) apply to its own motion, whatever the word order (RS-274NGC order of execution).
- An axis word without a G word moves with the modal motion (G0/G1/G2/G3); an omitted axis keeps
  its last value; under G91 axis words are increments; under G20 linear axis words, I J K and R
  are inches and are converted to mm (×25.4), rotary axis words (A, B, C) stay in degrees and
  are never wrapped (``C-399.8`` stays -399.8).
- G53 is non-modal: its axis words are machine coordinates and are reported as written, with
  ``work_offset == 53`` on that block; the following blocks see those values as the last axis
  values (the reader does not know the work-offset table; the caller must).
- G80 cancels a canned cycle and keeps the modal G0/G1 (Fanuc semantics, group 09).
- G43 without H takes the tool last loaded by ``M6`` (T word) or ``M61 Q``, else ``None``.
- A change of G20/G21 without a new F reinterprets the F number in the new unit.
- Arcs (G2/G3, I J K or R form, all three planes, helical, full circles, LinuxCNC ``P`` turns)
  are linearised within ``arc_tolerance`` (see :mod:`.arcs` for the conventions and the radius
  tolerance).

Refused with :class:`~machtool.exceptions.UnsupportedBlockError` (or passed through as
:attr:`~machtool.gcode.BlockKind.UNKNOWN` with ``passthrough_unknown``): see :mod:`.lexer` for the
syntax-level refusals, plus M98/M97/M99/M198 subprograms; canned cycles (G73, G74, G76,
G81..G89) and their modal continuation lines until G80 or a G0..G3; G47 engraving; G68/G68.x,
G53.1, G53.6 tilted planes and coordinate rotation (G69 is copied); G10, G52, G92.x coordinate
changes; G28/G30 reference returns; G38.x probing; G5.x splines; G7/G8; G33; G41/G42 cutter
compensation with a move; G43.1/G43.2/G44; axis letters the machine does not have; unknown G
codes and letters; P, Q, L, E, H, I, J, K, R words without a code that uses them; TCP modes
(G43.4, G43.5, G234, M128, TRAORI, LinuxCNC M428) unless ``allow_tcp``.

TCP state: G43.4, G43.5 and G234 are switched off by G49 (or G43); M428, M128 and TRAORI by
M429, M129 and TRAFOOF (a G49 does not end a LinuxCNC M428 kinematics switch).

Passthrough caveat: after an UNKNOWN block the modal state is what the reader could still infer:
from a refused block its literal words (G and M codes, F, T, H; e.g. the G91 of ``G28 G91 Z0``),
from a line that could not be lexed (macro, expression) only literal G0..G3. Its axis positions
keep their prior values (``Block.start`` of the UNKNOWN block; its ``points`` are empty). Because
the control may then be elsewhere, the reader marks as *unknown* the axes the passed-through
block names (all axes after a subprogram call, an o-word, a tilted-plane or an unknown G code, or
a G28/G30 without axis words), and the modal motion as unknown after codes of the motion group
(G38.x, G5.x, G33, unknown G codes). While an axis or the motion is unknown, motion blocks are
passed through as UNKNOWN too; a block's absolute axis words make those axes known again. Blocks
after a passthrough can still be off by what the unknown line did to the coordinate system
(G92, G10, G52 offsets) — passthrough keeps the program running as written, it cannot make such
programs compensable.
"""

from __future__ import annotations

import io
import math
import re
from collections import deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass, replace
from itertools import chain, islice
from operator import itemgetter

import numpy as np

from machtool.exceptions import AxisValueError, GcodeError, UnsupportedBlockError
from machtool.gcode.arcs import (
    DEFAULT_RADIUS_TOLERANCE,
    DEFAULT_RELATIVE_RADIUS_TOLERANCE,
    arc_centre_from_radius,
    linearise_arc,
)
from machtool.gcode.block import Block, BlockKind
from machtool.gcode.dialects import Dialect, guess_dialect
from machtool.gcode.lexer import lex_line
from machtool.gcode.modal import FeedMode, ModalState, Motion, Plane
from machtool.gcode.runs import (
    MIN_RUN,
    LineRun,
    LineScan,
    Shape,
    forward_fill,
    scan_lines,
    shape_for,
    true_runs,
)

__all__ = ["ROTARY_LETTERS", "ProgramReader", "ReaderOptions"]

#: Axis letters G-code knows. A B C are rotary [deg], the others linear [mm or inch].
AXIS_LETTERS = frozenset("XYZABCUVW")
#: Rotary axis letters.
ROTARY_LETTERS = frozenset("ABC")
#: Letters of parameter words (not axes, not G/M/N).
_PARAM_LETTERS = frozenset("FSTDHPQLEIJKR")
#: Lines looked at to guess the dialect.
_GUESS_LINES = 200
#: mm per inch.
_MM_PER_INCH = 25.4
#: Default radius tolerance under G20 [mm]: 0.0002 in.
_INCH_RADIUS_TOLERANCE = 0.0002 * _MM_PER_INCH

_MOTIONS = (Motion.RAPID, Motion.LINEAR, Motion.ARC_CW, Motion.ARC_CCW)
_HEAD = itemgetter(0)
_TAIL = itemgetter(slice(1, None))


# G codes (x10, G90.1 -> 901) that machtool interprets, by modal group.
_G_GROUP: dict[int, str] = {
    0: "motion", 10: "motion", 20: "motion", 30: "motion",
    40: "nonmodal", 530: "nonmodal",
    150: "polar",
    170: "plane", 180: "plane", 190: "plane",
    200: "units", 210: "units",
    400: "cutter", 410: "cutter", 420: "cutter", 411: "cutter", 421: "cutter",
    430: "tool", 490: "tool", 434: "tool", 435: "tool", 2340: "tool",
    540: "wcs", 550: "wcs", 560: "wcs", 570: "wcs", 580: "wcs", 590: "wcs",
    610: "path", 611: "path", 640: "path",
    690: "rotation",
    730: "cycle", 740: "cycle", 760: "cycle", 800: "cycle", 810: "cycle", 820: "cycle",
    830: "cycle", 840: "cycle", 850: "cycle", 860: "cycle", 870: "cycle", 880: "cycle",
    890: "cycle",
    900: "distance", 910: "distance",
    901: "arc_distance", 911: "arc_distance",
    930: "feed", 940: "feed", 950: "feed",
    960: "spindle", 970: "spindle",
    980: "return", 990: "return",
    2550: "dwo",
}  # fmt: skip

_CYCLES = frozenset({730, 740, 760, 810, 820, 830, 840, 850, 860, 870, 880, 890})
_TCP_G = {434: "G43.4", 435: "G43.5", 2340: "G234"}

_UNSUPPORTED_G: dict[int, str] = {
    50: "G5 spline", 51: "G5.1 spline", 52: "G5.2 NURBS", 53: "G5.3 NURBS",
    70: "G7 lathe diameter mode", 80: "G8 lathe radius mode",
    100: "G10 (data setting / coordinate system change)",
    160: "G16 polar coordinates",
    280: "G28 reference point return", 281: "G28.1 reference point setting",
    300: "G30 reference point return", 301: "G30.1 reference point setting",
    330: "G33 spindle-synchronised motion", 331: "G33.1 rigid tapping",
    382: "G38.2 probing", 383: "G38.3 probing", 384: "G38.4 probing", 385: "G38.5 probing",
    431: "G43.1 dynamic tool length offset", 432: "G43.2 additional tool length offset",
    440: "G44 negative tool length offset",
    470: "G47 engraving",
    500: "G50 scaling cancel / spindle limit", 501: "G50.1 mirror cancel",
    510: "G51 scaling", 511: "G51.1 mirror image",
    520: "G52 local coordinate system",
    531: "G53.1 tilted work plane (tool axis alignment)",
    536: "G53.6 tilted work plane (tool axis alignment)",
    541: "G54.1 extended work offset",
    591: "G59.1 work offset", 592: "G59.2 work offset", 593: "G59.3 work offset",
    680: "G68 coordinate rotation", 682: "G68.2 tilted work plane",
    683: "G68.3 tilted work plane", 684: "G68.4 incremental tilted work plane",
    920: "G92 coordinate system offset", 921: "G92.1 coordinate system offset",
    922: "G92.2 coordinate system offset", 923: "G92.3 coordinate system offset",
    2540: "G254 dynamic work offset",
}  # fmt: skip

_M_SUBPROGRAM = frozenset({97, 98, 99, 198})
_M_TCP_ON = {128: "M128", 428: "M428"}
_M_TCP_OFF = frozenset({129, 429})
_M_IO = frozenset({62, 63, 64, 65, 66, 67, 68})

_FEED_MODES = {930: FeedMode.INVERSE_TIME, 940: FeedMode.PER_MINUTE, 950: FeedMode.PER_REVOLUTION}
_PLANES = {170: Plane.XY, 180: Plane.ZX, 190: Plane.YZ}
_CENTRE_LETTERS = frozenset("IJK")

# Refused G codes after which every axis position is unknown (frames, tilted planes, remaps).
_G_ALL_AXES_UNKNOWN = frozenset({70, 80, 160, 510, 511, 520, 531, 536, 680, 682, 683, 684, 2540})
# Refused G codes that are (or may be) in the motion group: the modal motion is then unknown.
_G_MOTION_UNKNOWN = frozenset({50, 51, 52, 53, 330, 331, 382, 383, 384, 385, 470})

# Scanning lines that could not be lexed (passthrough only).
_PAREN_COMMENT = re.compile(r"\([^)]*\)")
_NAMED_PARAMETER = re.compile(r"<[^>]*>")
_SCAN_WORD = re.compile(r"([A-Za-z])[ \t]*([-+]?[ \t]*(?:[\d.]+|#|\[))")
_CONTROL_FLOW = re.compile(
    r"^\s*o\s*[<\d]|GOTO|\bIF\b|WHILE|END\s*\d|\bDO\s*\d|M\s*0*(?:97|98|99|198)(?![\d.])",
    re.IGNORECASE,
)


def _gname(code: int) -> str:
    """``901`` → ``"G90.1"``."""
    major, minor = divmod(code, 10)
    return f"G{major}" if minor == 0 else f"G{major}.{minor}"


def _options_error(text: str, reason: str) -> GcodeError:
    return GcodeError("<options>", 0, text, reason)


@dataclass(frozen=True, slots=True)
class ReaderOptions:
    """How :class:`ProgramReader` reads a program.

    Attributes:
        dialect: :class:`~machtool.gcode.Dialect`; AUTO guesses from the first 200 lines.
        arc_tolerance: Chord tolerance of arc linearisation: the largest sagitta [mm].
        linearise_arcs: Linearise G2/G3; if False, arcs are refused (UnsupportedBlockError).
        passthrough_unknown: Pass unsupported blocks through as UNKNOWN instead of raising.
        allow_tcp: Accept TCP modes (the program is then in the workpiece frame); if False a block
            switching TCP on is refused.
        initial: Axis values before the first block by letter [mm, deg]; missing axes start at 0.
        radius_tolerance: Largest difference of an arc's start and end radius [mm] (the larger of
            this and ``relative_radius_tolerance × radius`` applies). ``None``: 0.002 mm under
            G21 and 0.0002 in (0.00508 mm) under G20, i.e. twice the last digit of a program
            written with 3 (mm) or 4 (inch) decimals, so that rounded end points and centres pass.
        relative_radius_tolerance: Largest relative difference of an arc's start and end radius.
        line_runs: In :meth:`ProgramReader.batches`, read runs of simple motion lines as arrays
            (:mod:`machtool.gcode.runs`); False reads every line as a Block (same meaning,
            slower).
    """

    dialect: Dialect = Dialect.AUTO
    arc_tolerance: float = 0.001
    linearise_arcs: bool = True
    passthrough_unknown: bool = False
    allow_tcp: bool = False
    initial: Mapping[str, float] | None = None
    radius_tolerance: float | None = None
    relative_radius_tolerance: float = DEFAULT_RELATIVE_RADIUS_TOLERANCE
    line_runs: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.dialect, Dialect):
            raise _options_error(f"dialect={self.dialect!r}", "must be a Dialect")
        for name in ("arc_tolerance", "radius_tolerance", "relative_radius_tolerance"):
            value = getattr(self, name)
            if value is None and name == "radius_tolerance":
                continue
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or value <= 0
            ):
                raise _options_error(f"{name}={value!r}", "must be a positive finite number")


class ProgramReader:
    """Read a G-code program block by block.

    Example::

        with open(path, encoding="utf-8", errors="surrogateescape", newline="") as f:
            for block in ProgramReader(f, axes=("X", "Y", "Z", "B", "C"), file=path).blocks():
                ...

    Open the file with ``newline=""`` so that CRLF line endings are kept (and with
    ``errors="surrogateescape"`` so that any byte survives a round trip).

    Args:
        lines: Source lines with their line endings (an open text file, a list of lines), or a
            whole program as one string.
        axes: The machine's axis letters in machine order, e.g. ``("X", "Y", "Z", "B", "C")``.
        file: Name of the program for error messages.
        options: :class:`ReaderOptions`.

    Raises:
        AxisValueError: ``axes`` are not distinct axis letters, or ``initial`` names an axis the
            machine does not have or holds a non-finite value.
    """

    def __init__(
        self,
        lines: Iterable[str],
        *,
        axes: Sequence[str],
        file: str = "<string>",
        options: ReaderOptions | None = None,
    ) -> None:
        if options is None:
            options = ReaderOptions()
        if isinstance(lines, str):
            lines = io.StringIO(lines, newline="")
        axes_t = tuple(str(a).upper() for a in axes)
        if not axes_t:
            raise AxisValueError(repr(tuple(axes)), "the machine needs at least one axis")
        for a in axes_t:
            if a not in AXIS_LETTERS:
                valid = " ".join(sorted(AXIS_LETTERS))
                raise AxisValueError(a, f"not an axis letter (valid: {valid})")
        if len(set(axes_t)) != len(axes_t):
            raise AxisValueError(" ".join(axes_t), "axis letters must be distinct")
        self._lines = lines
        self.axes: tuple[str, ...] = axes_t
        self.file = str(file)
        self.options = options
        self._dialect = options.dialect
        self._ax_index = {a: i for i, a in enumerate(axes_t)}
        self._inch_scale = tuple(1.0 if a in ROTARY_LETTERS else _MM_PER_INCH for a in axes_t)
        self._unit_scale = (1.0,) * len(axes_t)
        start = [0.0] * len(axes_t)
        if options.initial:
            for key, value in options.initial.items():
                letter = str(key).upper()
                if letter not in self._ax_index:
                    raise AxisValueError(
                        str(key), f"not an axis of this machine (axes: {' '.join(axes_t)})"
                    )
                try:
                    v = float(value)
                except (TypeError, ValueError):
                    raise AxisValueError(repr(value), f"initial {letter} is not a number") from None
                if not math.isfinite(v):
                    raise AxisValueError(repr(value), f"initial {letter} is not finite")
                start[self._ax_index[letter]] = v
        # Modal state.
        self._pos: tuple[float, ...] = tuple(start)
        self._motion: int | None = None
        self._feed_raw: float | None = None
        self._feed_mode = FeedMode.PER_MINUTE
        self._inch = False
        self._incremental = False
        self._arc_incremental = True
        self._plane = Plane.XY
        self._tool: int | None = None
        self._wcs: int | None = None
        self._tcp_g = False
        self._tcp_m = False
        self._tcp_since = 0
        self._comp: tuple[int, int] | None = None
        self._cycle: tuple[int, int] | None = None
        self._loaded_tool: int | None = None
        self._pending_tool: int | None = None
        self._snap = ModalState()
        self._started = False
        self._shapes: dict[str, Shape | None] = {}
        # Passthrough bookkeeping: axes whose value is unknown (bit mask), motion mode unknown,
        # and the line of the last passed-through block that made them so.
        self._all_axes = (1 << len(axes_t)) - 1
        self._unknown_axes = 0
        self._motion_unknown = False
        self._uncertain_line = 0

    # ------------------------------------------------------------------ public helpers

    @property
    def dialect(self) -> Dialect:
        """The dialect in use (AUTO until reading has started and the guess was made)."""
        return self._dialect

    @property
    def position(self) -> tuple[float, ...]:
        """Absolute axis values after the last block read [mm, deg]."""
        return self._pos

    @property
    def state(self) -> ModalState:
        """Modal state after the last block read."""
        return self._snap

    def __iter__(self) -> Iterator[Block]:
        return self.blocks()

    # ------------------------------------------------------------------ reading

    def blocks(self) -> Iterator[Block]:
        """Yield one :class:`~machtool.gcode.Block` per source line, in order, streaming.

        Raises:
            GcodeError: A block cannot be read (bad syntax, bad arc geometry, …).
            UnsupportedBlockError: A block uses an unsupported feature (unless
                ``passthrough_unknown``).
        """
        return self._blocks(self._start())

    def batches(
        self, size: int = 20_000, *, executor: Executor | None = None
    ) -> Iterator[list[Block | LineRun]]:
        """Yield the program in groups of at most ``size`` source lines, in order, streaming.

        Each group is a list of :class:`~machtool.gcode.Block` objects and
        :class:`~machtool.gcode.runs.LineRun` objects: runs of consecutive simple motion lines
        (at least 32) read as arrays, which mean exactly what their lines read one by one
        (:meth:`blocks`) mean. With ``line_runs=False`` in the options, only Blocks.

        Args:
            size: Source lines per group.
            executor: Where to scan groups for runs (:func:`~machtool.gcode.runs.scan_lines`,
                a pure function of the text), e.g. a process pool: the next groups are read
                and submitted ahead while this one is interpreted. Default: in this thread.

        Raises:
            GcodeError: As :meth:`blocks`.
            UnsupportedBlockError: As :meth:`blocks`.
        """
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise _options_error(f"size={size!r}", "must be a positive integer")
        lines = iter(self._start())
        return self._batches(lines, size, executor)

    def _start(self) -> Iterable[str]:
        if self._started:
            raise GcodeError(self.file, 0, "", "a ProgramReader can be iterated only once")
        self._started = True
        lines: Iterable[str] = self._lines
        if self._dialect is Dialect.AUTO:
            it = iter(lines)
            head = list(islice(it, _GUESS_LINES))
            self._dialect = guess_dialect(head, max_lines=_GUESS_LINES)
            lines = chain(head, it)
        return lines

    def _batches(
        self, lines: Iterator[str], size: int, executor: Executor | None
    ) -> Iterator[list[Block | LineRun]]:
        runs = self.options.line_runs
        pending: deque[tuple[list[str], Future | None]] = deque()
        ahead = 3 if executor is not None and runs else 1
        n = 0
        while True:
            while len(pending) < ahead:
                group = list(islice(lines, size))
                if not group:
                    break
                future = executor.submit(scan_lines, group, self.axes) if ahead > 1 else None
                pending.append((group, future))
            if not pending:
                return
            group, future = pending.popleft()
            items: list[Block | LineRun] = []
            if not runs:
                scan = None
            elif future is not None:
                scan = future.result()
            else:
                scan = scan_lines(group, self.axes)
            if scan is None or not scan.valid.any():
                items.extend(self._blocks(group, n))
            else:
                self._group(group, n, scan, items)
            n += len(group)
            yield items

    def _group(self, group: list[str], n: int, scan: LineScan, items: list) -> None:
        """Read one group: runs of valid lines as LineRuns, the rest line by line."""
        valid = scan.valid
        run_start, run_stop = true_runs(valid)
        row = np.cumsum(valid) - valid  # index of each valid line in the scan's arrays
        done = 0
        for a, b in zip(run_start.tolist(), run_stop.tolist(), strict=True):
            if b - a < MIN_RUN:
                continue
            if done < a:
                items.extend(self._blocks(group[done:a], n + done))
            fast_ok, _, plain, _, _, _ = self._fast_state()
            if not (fast_ok and plain):
                # The run's first line may set what it lacks (the first G0 after the header).
                items.extend(self._blocks(group[a : a + 1], n + a))
                a += 1
                fast_ok, _, plain, _, _, _ = self._fast_state()
            if fast_ok and plain and b - a >= MIN_RUN:
                items.append(self._run(group, n, a, b, scan, int(row[a])))
            else:
                items.extend(self._blocks(group[a:b], n + a))
            done = b
        if done < len(group):
            items.extend(self._blocks(group[done:], n + done))

    def _run(self, group: list[str], n: int, a: int, b: int, scan: LineScan, r: int) -> LineRun:
        """The LineRun of lines ``a:b`` of a group (their scan rows start at ``r``)."""
        k = b - a
        words = scan.words.take(slice(r, r + k))
        ends = scan.ends[r : r + k]
        if not words.present.all():  # omitted axes keep their last value
            ends = forward_fill(ends, words.present, self._pos)
        mword = scan.mword[r : r + k]
        fvalue = scan.fvalue[r : r + k]
        motion = forward_fill(mword, mword >= 0, self._motion).astype(np.int8)
        feed = forward_fill(fvalue, ~np.isnan(fvalue), np.nan if self._feed_raw is None
                            else self._feed_raw)
        run = LineRun(
            first_line=n + a + 1, raws=group[a:b], start=self._pos, ends=ends, motion=motion,
            mword=mword, feed=feed, words=words, state=self._snap, shape_of=self._shape,
            dialect=self._dialect,
        )  # fmt: skip
        self._pos = tuple(ends[-1].tolist())
        self._motion = int(motion[-1])
        if not np.isnan(feed[-1]):
            self._feed_raw = float(feed[-1])
        return run

    def _shape(self, key: str) -> Shape | None:
        """The plan of a fast line whose word letters are ``key`` (``None``: not fast)."""
        plan = self._shapes.get(key, False)
        if plan is not False:
            return plan
        plan = shape_for(key, self.axes)
        if len(self._shapes) < 10_000:  # a memory guard against programs of distinct lines
            self._shapes[key] = plan
        return plan

    def _blocks(self, lines: Iterable[str], n: int = 0) -> Iterator[Block]:
        isfinite = math.isfinite
        copy_kind = BlockKind.COPY
        motion_kind = BlockKind.MOTION
        motions = _MOTIONS
        shapes = self._shapes
        shape_of = self._shape
        head = _HEAD
        tail = _TAIL
        slow = self._slow
        # Local copies of the state used by the fast path; re-read after every slow block.
        pos = self._pos
        motion = self._motion
        feed_raw = self._feed_raw
        fast_ok, scales, plain, incremental, fscale, snap = self._fast_state()
        feed = None if feed_raw is None else feed_raw * fscale
        for raw in lines:
            n += 1
            block = None
            if fast_ok and raw.isascii() and "e" not in raw and "E" not in raw and "_" not in raw:
                # Single-space separated words of the machine's axes, F, G0/G1 and a leading N
                # (the shape admits only those letters; float() rejects anything but a decimal
                # number once exponents, underscores and non-ASCII digits are excluded, and
                # nan/inf are caught by the finiteness check).
                toks = raw.split()
                if raw.count(" ") == len(toks) - 1:
                    key = "".join(map(head, toks))
                    plan = shapes.get(key, False)
                    if plan is False:
                        plan = shape_of(key)
                    if plan is not None:
                        try:
                            vals = list(map(float, map(tail, toks)))
                        except ValueError:
                            vals = None
                        if vals is not None and isfinite(sum(vals)):
                            m = motion
                            mword = None
                            gi = plan.g_index
                            if gi >= 0:
                                g = vals[gi]
                                mword = 0 if g == 0.0 else 1 if g == 1.0 else -1
                                m = mword
                            fi = plan.f_index
                            fv = vals[fi] if fi >= 0 else 0.0
                            if m is not None and m >= 0 and fv >= 0.0:
                                if fi >= 0:
                                    feed_raw = fv
                                    feed = fv * fscale
                                pairs = plan.pairs
                                if pairs:
                                    direct = plan.direct
                                    if plain and direct is not None:
                                        end = tuple(vals[direct[0] : direct[1]])
                                    else:
                                        tgt = list(pos)
                                        if incremental:
                                            for vi, ai in pairs:
                                                tgt[ai] += vals[vi] * scales[ai]
                                        else:
                                            for vi, ai in pairs:
                                                tgt[ai] = vals[vi] * scales[ai]
                                        end = tuple(tgt)
                                    motion = m
                                    block = Block(
                                        n, raw, motion_kind, None, motions[m], pos, (end,), feed,
                                        snap, toks, None, mword, plan,
                                    )  # fmt: skip
                                    pos = end
                                else:
                                    motion = m
                                    block = Block(
                                        n, raw, copy_kind, None, None, pos, (), feed, snap, toks,
                                        None, mword, plan,
                                    )  # fmt: skip
            if block is None:
                self._pos = pos
                self._motion = motion
                self._feed_raw = feed_raw
                if raw[-1:] == "\n":
                    body = raw[:-2] if raw[-2:-1] == "\r" else raw[:-1]
                elif raw[-1:] == "\r":
                    body = raw[:-1]
                else:
                    body = raw
                block = slow(n, raw, body)
                pos = self._pos
                motion = self._motion
                feed_raw = self._feed_raw
                fast_ok, scales, plain, incremental, fscale, snap = self._fast_state()
                feed = None if feed_raw is None else feed_raw * fscale
            yield block
        self._pos = pos
        self._motion = motion
        self._feed_raw = feed_raw

    def _fast_state(self) -> tuple[bool, tuple[float, ...], bool, bool, float, ModalState]:
        """State the fast path needs: allowed?, axis scales, G90 mm?, G91?, feed scale, snap."""
        tcp_blocked = (self._tcp_g or self._tcp_m) and not self.options.allow_tcp
        fast_ok = (
            self._cycle is None
            and self._comp is None
            and not tcp_blocked
            and not self._unknown_axes
            and not self._motion_unknown
            and (self._motion == 0 or self._motion == 1)
        )
        scales = self._inch_scale if self._inch else self._unit_scale
        fscale = (
            _MM_PER_INCH
            if self._inch and self._feed_mode is not FeedMode.INVERSE_TIME
            else 1.0
        )
        plain = not self._inch and not self._incremental
        return fast_ok, scales, plain, self._incremental, fscale, self._snap

    def _feed(self) -> float | None:
        if self._feed_raw is None:
            return None
        if self._inch and self._feed_mode is not FeedMode.INVERSE_TIME:
            return self._feed_raw * _MM_PER_INCH
        return self._feed_raw

    def _unknown(self, n: int, raw: str, reason: str, mword: int | None, toks, segs) -> Block:
        return Block(
            n, raw, BlockKind.UNKNOWN, reason, None, self._pos, (), self._feed(), self._snap,
            toks, segs, mword,
        )  # fmt: skip

    def _axes_text(self, mask: int) -> str:
        return " ".join(a for i, a in enumerate(self.axes) if mask >> i & 1)

    def _note_refused(
        self, n: int, gcodes: list[int], mcodes: list[int], axis_words: dict[int, float]
    ) -> None:
        """Record what a passed-through (refused) block may have changed."""
        self._uncertain_line = n
        mask = 0
        for idx in axis_words:
            mask |= 1 << idx
        unknown_g = [c for c in gcodes if c not in _G_GROUP and c not in _UNSUPPORTED_G]
        subprogram = any(m in _M_SUBPROGRAM for m in mcodes)
        if (
            subprogram
            or unknown_g
            or any(c in _G_ALL_AXES_UNKNOWN for c in gcodes)
            or (not axis_words and any(c in (280, 300) for c in gcodes))
        ):
            mask = self._all_axes
        self._unknown_axes |= mask
        if subprogram or unknown_g or any(c in _G_MOTION_UNKNOWN for c in gcodes):
            self._motion_unknown = True

    def _note_unlexable(self, n: int, text: str) -> None:
        """Infer what a passed-through line that could not be lexed may have changed."""
        self._uncertain_line = n
        code = _PAREN_COMMENT.sub(" ", text)
        semi = code.find(";")
        if semi >= 0:
            code = code[:semi]
        if _CONTROL_FLOW.search(code):
            self._unknown_axes = self._all_axes
            self._motion_unknown = True
            return
        for m in _SCAN_WORD.finditer(_NAMED_PARAMETER.sub(" ", code)):
            letter = m.group(1).upper()
            value = m.group(2).replace(" ", "").replace("\t", "")
            if letter == "G":
                if value[:1] in ("#", "[") or value.lstrip("+-")[:1] in ("#", "["):
                    self._motion_unknown = True
                else:
                    try:
                        v = float(value)
                    except ValueError:
                        continue
                    if v in (0.0, 1.0, 2.0, 3.0):
                        self._motion = int(v)
                        self._motion_unknown = False
            else:
                i = self._ax_index.get(letter)
                if i is not None:
                    self._unknown_axes |= 1 << i

    def _slow(self, n: int, raw: str, body: str) -> Block:
        """Lex and interpret a line that the fast path did not take."""
        try:
            lx = lex_line(body, dialect=self._dialect, file=self.file, line=n)
        except UnsupportedBlockError as e:
            if self.options.passthrough_unknown:
                # Only axis letters and literal G0..G3 are inferred from a line that cannot be
                # lexed; the writer resyncs its modal motion to the reader's.
                self._note_unlexable(n, body)
                return self._unknown(n, raw, e.reason, self._motion, None, None)
            raise
        if lx.program or (not lx.letters and not lx.keywords):
            return Block(
                n, raw, BlockKind.COPY, None, None, self._pos, (), self._feed(), self._snap,
                None, lx.segs, None,
            )  # fmt: skip
        return self._interpret(n, raw, body, lx.letters, lx.numbers, lx.keywords, lx.segs)

    # ------------------------------------------------------------------ interpretation

    def _interpret(
        self,
        n: int,
        raw: str,
        text: str,
        letters: list[str],
        numbers: list[str],
        keywords: list[str],
        segs: list[str],
    ) -> Block:
        file = self.file

        def err(reason: str) -> GcodeError:
            return GcodeError(file, n, text, reason)

        def number(t: str, letter: str) -> float:
            if " " in t or "\t" in t:
                t = t.replace(" ", "").replace("\t", "")
            v = float(t)
            if not math.isfinite(v):
                raise err(f"{letter} value is not a finite number")
            return v

        refusals: list[str] = []
        gcodes: list[int] = []
        mcodes: list[int] = []
        params: dict[str, float] = {}
        axis_words: dict[int, float] = {}
        for k, (letter, t) in enumerate(zip(letters, numbers, strict=True)):
            if letter == "G":
                v = number(t, "G")
                code = round(v * 10)
                if abs(v * 10 - code) > 1e-6 or code < 0:
                    raise err(f"G{t} is not a valid G code")
                if code not in gcodes:
                    gcodes.append(code)
            elif letter == "M":
                v = number(t, "M")
                if v != int(v) or v < 0:
                    raise err(f"M{t} is not a valid M code")
                mcodes.append(int(v))
            elif letter in self._ax_index:
                idx = self._ax_index[letter]
                if idx in axis_words:
                    raise err(f"axis word {letter} given twice")
                axis_words[idx] = number(t, letter)
            elif letter in AXIS_LETTERS:
                refusals.append(
                    f"axis {letter} is not an axis of this machine "
                    f"(machine axes: {' '.join(self.axes)})"
                )
            elif letter == "N":
                if k != 0:
                    raise err("N word (line number) not at the start of the block")
            elif letter in _PARAM_LETTERS:
                if letter in params:
                    raise err(f"{letter} word given twice")
                params[letter] = number(t, letter)
            elif letter == "O":
                refusals.append("O word inside a block is not supported")
            else:
                refusals.append(f"unknown letter {letter}")

        # ---- G codes: groups
        groups: dict[str, int] = {}
        for code in gcodes:
            group = _G_GROUP.get(code)
            if group is None:
                refusals.append(
                    f"{_UNSUPPORTED_G.get(code, _gname(code))} is not supported"
                )
                continue
            if group in groups:
                raise err(
                    f"{_gname(groups[group])} and {_gname(code)} are in the same modal group"
                )
            groups[group] = code
        has_g4 = groups.get("nonmodal") == 40
        has_g53 = groups.get("nonmodal") == 530

        # ---- tentative new modal state
        feed_mode = _FEED_MODES.get(groups.get("feed", 0), self._feed_mode)
        plane = _PLANES.get(groups.get("plane", 0), self._plane)
        inch = {200: True, 210: False}.get(groups.get("units", 0), self._inch)
        incremental = {900: False, 910: True}.get(groups.get("distance", 0), self._incremental)
        arc_incremental = {901: False, 911: True}.get(
            groups.get("arc_distance", 0), self._arc_incremental
        )
        wcs = self._wcs
        if "wcs" in groups:
            wcs = groups["wcs"] // 10
        feed_raw = self._feed_raw
        if "F" in params:
            if params["F"] < 0:
                raise err("feed rate F is negative")
            feed_raw = params["F"]
        comp = self._comp
        if "cutter" in groups:
            comp = None if groups["cutter"] == 400 else (groups["cutter"], n)
        cycle = self._cycle
        motion = self._motion
        mword = None
        if "motion" in groups:
            mword = groups["motion"] // 10
            motion = mword
            cycle = None
        if "cycle" in groups:
            c = groups["cycle"]
            if c == 800:
                cycle = None
            else:
                if "motion" in groups:
                    raise err(f"{_gname(c)} and {_gname(groups['motion'])} in one block")
                cycle = (c, n)
                refusals.append(f"canned cycle {_gname(c)} is not supported")
        # tools
        pending_tool = self._pending_tool
        loaded_tool = self._loaded_tool
        if "T" in params:
            tv = params["T"]
            if tv != int(tv) or tv < 0:
                raise err("tool number T must be a non-negative integer")
            pending_tool = int(tv)
        if 6 in mcodes:
            loaded_tool = pending_tool
        if 61 in mcodes:
            if "Q" not in params:
                raise err("M61 needs a Q word (tool number)")
            qv = params["Q"]
            if qv != int(qv) or qv < 0:
                raise err("M61 Q must be a non-negative integer")
            loaded_tool = int(qv)
        tool = self._tool
        tcp_g = self._tcp_g
        tcp_m = self._tcp_m
        switched_on: list[str] = []
        h_used = False
        if "tool" in groups:
            c = groups["tool"]
            if c == 490:
                tool = None
                tcp_g = False
            else:
                if "H" in params:
                    hv = params["H"]
                    if hv != int(hv) or hv < 0:
                        raise err("tool offset number H must be a non-negative integer")
                    tool = int(hv)
                    h_used = True
                else:
                    tool = loaded_tool
                if c in _TCP_G:
                    if not (tcp_g or tcp_m):
                        switched_on.append(_TCP_G[c])
                    tcp_g = True
                else:
                    tcp_g = False
        for m in mcodes:
            if m in _M_SUBPROGRAM:
                refusals.append(f"M{m} subprogram call/return is not supported")
            elif m in _M_TCP_ON:
                if not (tcp_g or tcp_m):
                    switched_on.append(_M_TCP_ON[m])
                tcp_m = True
            elif m in _M_TCP_OFF:
                tcp_m = False
        for kw in keywords:
            if kw == "TRAORI":
                if not (tcp_g or tcp_m):
                    switched_on.append("TRAORI")
                tcp_m = True
            else:  # TRAFOOF
                tcp_m = False
        tcp = tcp_g or tcp_m
        allow_tcp = self.options.allow_tcp
        if switched_on and not allow_tcp:
            refusals.append(
                f"TCP mode {switched_on[0]} switched on: the program's X Y Z are then the tool "
                "tip in the workpiece frame; read it with --program-frame tcp"
            )

        # ---- motion
        arc_params = [c for c in ("I", "J", "K", "R") if c in params]
        if has_g4 and axis_words:
            x = self._ax_index.get("X")
            if x is not None and set(axis_words) == {x}:
                axis_words = {}  # Fanuc G04 X<seconds>: a dwell time, not an axis
            else:
                raise err("axis words in a G4 dwell block")
        is_arc = motion in (2, 3) and bool(axis_words or (arc_params and "R" not in params))
        moves = bool(axis_words) or is_arc
        uncertain: list[str] = []
        if moves and not refusals:
            if cycle is not None and "motion" not in groups:
                refusals.append(
                    f"axis words in canned cycle {_gname(cycle[0])} (modal since line "
                    f"{cycle[1]}) are not supported"
                )
            elif self._motion_unknown and "motion" not in groups:
                uncertain.append(
                    "motion mode unknown after the block passed through at line "
                    f"{self._uncertain_line}"
                )
            elif motion is None:
                raise err("axis words but no motion mode (G0, G1, G2, G3) in effect")
            if self._unknown_axes:
                uncertain.append(
                    f"position of axis {self._axes_text(self._unknown_axes)} unknown after the "
                    f"block passed through at line {self._uncertain_line}"
                )
            if comp is not None:
                refusals.append(
                    f"move under cutter radius compensation {_gname(comp[0])} (active since line "
                    f"{comp[1]}): the control would offset the path; cancel it with G40"
                )
            if tcp and not allow_tcp:
                refusals.append(
                    f"move under a TCP mode (active since line {self._tcp_since}): the "
                    "program's X Y Z are the tool tip in the workpiece frame; read it with "
                    "--program-frame tcp"
                )
            if has_g53:
                if incremental:
                    raise err("G53 needs absolute distance mode (G90)")
                if is_arc:
                    raise err("G53 cannot be used with an arc (G2/G3)")
            if is_arc and not self.options.linearise_arcs:
                refusals.append(
                    f"arc {_gname(motion * 10)}: arc linearisation is off (enable it and set the "
                    "chord tolerance with --arc-tolerance)"
                )
            if is_arc:
                for letter in plane.axes:
                    if letter not in self._ax_index:
                        refusals.append(
                            f"arc in the {plane.name} plane needs axis {letter}, which this "
                            "machine does not have"
                        )
                        break
        if not refusals:
            for letter in params:
                if letter in "FSTD":
                    continue
                if letter == "H":
                    ok = h_used
                elif letter == "P":
                    ok = (
                        has_g4
                        or groups.get("path") == 640
                        or is_arc
                        or bool(_M_IO.intersection(mcodes))
                    )
                elif letter == "Q":
                    ok = groups.get("path") == 640 or 61 in mcodes or bool(
                        _M_IO.intersection(mcodes)
                    )
                elif letter in "LE":
                    ok = bool(_M_IO.intersection(mcodes))
                else:  # I J K R
                    ok = is_arc
                if not ok:
                    if letter == "E":
                        refusals.append("unknown letter E")
                    else:
                        refusals.append(f"{letter} word without a code that uses it")
                    break

        def apply() -> None:
            self._feed_mode = feed_mode
            self._plane = plane
            self._inch = inch
            self._incremental = incremental
            self._arc_incremental = arc_incremental
            self._wcs = wcs
            self._feed_raw = feed_raw
            self._comp = comp
            self._cycle = cycle
            self._motion = motion
            if "motion" in groups:
                self._motion_unknown = False
            self._pending_tool = pending_tool
            self._loaded_tool = loaded_tool
            self._tool = tool
            if tcp and not (self._tcp_g or self._tcp_m):
                self._tcp_since = n
            self._tcp_g = tcp_g
            self._tcp_m = tcp_m
            snap = self._snap
            if (
                snap.feed_mode is not feed_mode
                or snap.inch != inch
                or snap.incremental != incremental
                or snap.arc_incremental != arc_incremental
                or snap.plane is not plane
                or snap.tool != tool
                or snap.work_offset != wcs
                or snap.tcp != tcp
            ):
                self._snap = ModalState(
                    feed_mode, inch, incremental, arc_incremental, plane, tool, wcs, tcp
                )

        if refusals or uncertain:
            if refusals and not self.options.passthrough_unknown:
                raise UnsupportedBlockError(file, n, text, refusals[0])
            motion_was_unknown = self._motion_unknown and "motion" not in groups
            apply()
            block = self._unknown(n, raw, "; ".join(refusals or uncertain), mword, None, segs)
            if refusals:
                self._note_refused(n, gcodes, mcodes, axis_words)
            elif (not incremental or has_g53) and not motion_was_unknown:
                # Only the start was unknown: absolute axis words are known values again.
                scales = self._inch_scale if inch else self._unit_scale
                pos = list(self._pos)
                for idx, v in axis_words.items():
                    pos[idx] = v * scales[idx]
                    self._unknown_axes &= ~(1 << idx)
                self._pos = tuple(pos)
            return block

        start = self._pos
        if not moves:
            apply()
            snap = self._snap if not has_g53 else replace(self._snap, work_offset=53)
            return Block(
                n, raw, BlockKind.COPY, None, None, start, (), self._feed(), snap, None, segs,
                mword,
            )  # fmt: skip

        scales = self._inch_scale if inch else self._unit_scale
        tgt = list(start)
        relative = incremental and not has_g53
        for idx, v in axis_words.items():
            if relative:
                tgt[idx] = start[idx] + v * scales[idx]
            else:
                tgt[idx] = v * scales[idx]
        end = tuple(tgt)
        if not math.isfinite(sum(end)):
            raise err("axis value is not finite")
        if is_arc:
            points = self._arc(
                n, text, start, end, motion, plane, params, inch, arc_incremental, err
            )
        else:
            points = (end,)
        apply()
        self._pos = end
        snap = self._snap if not has_g53 else replace(self._snap, work_offset=53)
        return Block(
            n, raw, BlockKind.MOTION, None, _MOTIONS[motion], start, points, self._feed(), snap,
            None, segs, mword,
        )  # fmt: skip

    def _arc(
        self,
        n: int,
        text: str,
        start: tuple[float, ...],
        end: tuple[float, ...],
        motion: int,
        plane: Plane,
        params: dict[str, float],
        inch: bool,
        arc_incremental: bool,
        err,
    ) -> tuple[tuple[float, ...], ...]:
        """Linearised points of one arc block."""
        scale = _MM_PER_INCH if inch else 1.0
        ia = self._ax_index[plane.axes[0]]
        ib = self._ax_index[plane.axes[1]]
        la, lb = plane.centre_letters
        for letter in _CENTRE_LETTERS.difference((la, lb)):
            if letter in params:
                raise err(f"{letter} word is not used by an arc in the {plane.name} plane")
        clockwise = motion == 2
        opts = self.options
        radius_tolerance = opts.radius_tolerance
        if radius_tolerance is None:
            radius_tolerance = _INCH_RADIUS_TOLERANCE if inch else DEFAULT_RADIUS_TOLERANCE
        if "R" in params:
            if la in params or lb in params:
                raise err("an arc has either R or I J K, not both")
            centre = arc_centre_from_radius(
                (start[ia], start[ib]),
                (end[ia], end[ib]),
                params["R"] * scale,
                clockwise,
                radius_tolerance=radius_tolerance,
                relative_tolerance=opts.relative_radius_tolerance,
                file=self.file,
                line=n,
                text=text,
            )
        else:
            if la not in params and lb not in params:
                raise err(f"arc without a centre ({la} {lb}) or a radius (R)")
            oa = params.get(la, 0.0) * scale
            ob = params.get(lb, 0.0) * scale
            centre = (start[ia] + oa, start[ib] + ob) if arc_incremental else (oa, ob)
        turns = 1
        if "P" in params:
            p = params["P"]
            if p != int(p) or p < 1:
                raise err("arc turns P must be a positive integer")
            turns = int(p)
        return linearise_arc(
            start,
            end,
            centre,
            (ia, ib),
            clockwise,
            opts.arc_tolerance,
            turns=turns,
            radius_tolerance=radius_tolerance,
            relative_tolerance=opts.relative_radius_tolerance,
            file=self.file,
            line=n,
            text=text,
        )
