"""Modal state of a G-code program: the settings that stay in effect from block to block.

:class:`ModalState` is an immutable snapshot shared by every block read while it is in effect, so
that a million blocks cost one object as long as no mode changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum

__all__ = ["FeedMode", "ModalState", "Motion", "Plane"]


class Motion(IntEnum):
    """Motion mode of a block (modal group 1). Compares equal to the G number.

    Attributes:
        RAPID: G0.
        LINEAR: G1.
        ARC_CW: G2, clockwise looking from the positive end of the plane normal.
        ARC_CCW: G3, counter-clockwise looking from the positive end of the plane normal.
    """

    RAPID = 0
    LINEAR = 1
    ARC_CW = 2
    ARC_CCW = 3


class FeedMode(Enum):
    """Feed-rate mode (modal group 5).

    Attributes:
        INVERSE_TIME: G93, F is the inverse of the time of the move [1/min].
        PER_MINUTE: G94, F is a speed [mm/min] (or [in/min] under G20).
        PER_REVOLUTION: G95, F is a feed per spindle revolution [mm/rev] (or [in/rev]).
    """

    INVERSE_TIME = 93
    PER_MINUTE = 94
    PER_REVOLUTION = 95


class Plane(Enum):
    """Arc plane (modal group 2), named by its two axes in right-handed order.

    The pair is ordered so that the first axis crossed with the second gives the plane normal:
    ``X × Y = Z`` (G17), ``Z × X = Y`` (G18), ``Y × Z = X`` (G19). G3 turns from the first axis
    towards the second (counter-clockwise seen from the positive end of the normal).

    Attributes:
        XY: G17, normal Z, centre words I J.
        ZX: G18, normal Y, centre words K I (Z offset K, X offset I).
        YZ: G19, normal X, centre words J K.
    """

    XY = 17
    ZX = 18
    YZ = 19

    @property
    def axes(self) -> tuple[str, str]:
        """The two axis letters of the plane, first × second = normal."""
        return _PLANE_AXES[self]

    @property
    def normal(self) -> str:
        """The letter of the axis normal to the plane (the helix axis)."""
        return _PLANE_NORMAL[self]

    @property
    def centre_letters(self) -> tuple[str, str]:
        """The centre-offset letters for the plane's first and second axis."""
        return _PLANE_CENTRE[self]


_PLANE_AXES = {Plane.XY: ("X", "Y"), Plane.ZX: ("Z", "X"), Plane.YZ: ("Y", "Z")}
_PLANE_NORMAL = {Plane.XY: "Z", Plane.ZX: "Y", Plane.YZ: "X"}
_PLANE_CENTRE = {Plane.XY: ("I", "J"), Plane.ZX: ("K", "I"), Plane.YZ: ("J", "K")}


@dataclass(frozen=True, slots=True)
class ModalState:
    """The modes in effect for a block.

    Attributes:
        feed_mode: G93 / G94 / G95.
        inch: G20 in effect (program lengths in inches); False for G21 (millimetres).
        incremental: G91 in effect (axis words are increments); False for G90.
        arc_incremental: G91.1 in effect (I J K relative to the arc start, the default); False
            for G90.1 (I J K absolute).
        plane: G17 / G18 / G19.
        tool: H number of the active tool-length offset (G43 H.., G43.4 H..), or ``None`` under
            G49 or when no offset was ever stated.
        work_offset: Active work offset 54..59 (G54..G59), ``None`` if none was stated, or 53 for
            a block carrying the non-modal G53 (its axis words are machine coordinates).
        tcp: A tool-centre-point mode (G43.4, G43.5, G234, M128, TRAORI, LinuxCNC M428) is active.
    """

    feed_mode: FeedMode = FeedMode.PER_MINUTE
    inch: bool = False
    incremental: bool = False
    arc_incremental: bool = True
    plane: Plane = Plane.XY
    tool: int | None = None
    work_offset: int | None = None
    tcp: bool = False
