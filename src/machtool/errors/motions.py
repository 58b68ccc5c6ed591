"""Position-dependent error motions of one axis (ISO 230-1 PDGEPs, SPEC section 3).

An error motion gives, for every position of its axis, the six components of the error of the moved
axis frame, in :data:`~machtool.errors.catalogue.COMPONENTS` order ``(EX*, EY*, EZ*, EA*, EB*,
EC*)``: translations [m] then rotations [rad]. The motions enter the axis Jacobian through their
derivative, so each one returns its exact value *and* its exact derivative with respect to the axis
position ([m/m], [rad/m] for a linear axis; [m/rad], [rad/rad] for a rotary one).

Two representations are provided:

* :class:`TableMotion`: measured tables, linearly interpolated (periodic over one turn for rotary
  axes);
* :class:`PolynomialMotion`: polynomials of the axis position.

Everything is in SI units; files state their own units and are converted by
:mod:`machtool.errors.io`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from machtool.errors.catalogue import AXES, COMPONENTS
from machtool.exceptions import MachtoolError, explained

#: One turn [rad].
TWO_PI = 2.0 * math.pi

#: Relative tolerance on the span of a periodic table for it to count as a full turn.
TURN_RTOL = 1e-12
#: Relative tolerance on the equality of the first and last rows of a full-turn table.
WRAP_RTOL = 1e-9
#: Absolute tolerance on that equality [m] or [rad].
WRAP_ATOL = 1e-15

_NCOMP = len(COMPONENTS)


class InvalidErrorMotionError(MachtoolError):
    """An error motion cannot be built from the data given.

    The loader of error files catches it and re-raises it as
    :class:`~machtool.exceptions.ErrorFileError` naming the file and the entry.

    Attributes:
        axis: The axis of the motion (as given).
        reason: What is wrong.
        row: 0-based table row concerned, or ``None``.
        valid: What would have been valid, or ``None``.
    """

    def __init__(
        self, axis: str, reason: str, row: int | None = None, valid: str | None = None
    ) -> None:
        self.axis = str(axis)
        self.reason = reason
        self.row = row
        self.valid = valid
        where = f" (row {row})" if row is not None else ""
        super().__init__(explained(f"error motion of axis {self.axis}{where}: {reason}", valid))


class ErrorMotion(ABC):
    """The six error motions of one axis as functions of its position.

    Attributes:
        axis: Axis letter (``"X"`` ... ``"C"``).
        periodic: ``True`` for a rotary axis: the motion has period 2π in the axis position.
    """

    axis: str
    periodic: bool

    @abstractmethod
    def evaluate(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and derivatives of the six components at a batch of axis positions.

        Args:
            position: Axis positions, shape (N,), [m] for a linear axis, [rad] for a rotary one.
                NaN positions give NaN values and derivatives.

        Returns:
            ``(values, derivatives)``, each of shape (N, 6) in COMPONENTS order: values in
            [m] (components 0..2) and [rad] (3..5); derivatives per [m] or per [rad] of axis
            position.

        Raises:
            ValueError: If ``position`` is not one-dimensional.
        """

    @abstractmethod
    def scaled(self, factor: float) -> ErrorMotion:
        """The same motion with every component multiplied by ``factor``.

        Args:
            factor: Dimensionless, finite.

        Returns:
            A new motion.
        """

    @property
    @abstractmethod
    def is_zero(self) -> bool:
        """Whether every component is identically zero."""

    def evaluate_one(self, position: float) -> tuple[np.ndarray, np.ndarray]:
        """Values and derivatives at a single axis position.

        Args:
            position: Axis position, [m] (linear axis) or [rad] (rotary axis).

        Returns:
            ``(values, derivatives)``, each of shape (6,), units as in :meth:`evaluate`.
        """
        values, derivatives = self.evaluate(np.array([float(position)]))
        return values[0], derivatives[0]


def _as_positions(position: np.ndarray) -> np.ndarray:
    p = np.asarray(position, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"position must be one-dimensional, shape (N,); got shape {p.shape}")
    return p


def _check_axis_and_flag(axis: object, periodic: object) -> None:
    if not isinstance(axis, str) or axis not in AXES:
        raise InvalidErrorMotionError(
            str(axis), "not an axis letter", valid="upper-case " + ", ".join(AXES)
        )
    if not isinstance(periodic, (bool, np.bool_)):
        raise InvalidErrorMotionError(axis, f"periodic must be a bool, got {periodic!r}")


def _frozen_array(data: object, axis: str, what: str) -> np.ndarray:
    try:
        array = np.array(data, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidErrorMotionError(axis, f"{what} are not numbers ({exc})") from None
    array = array + 0.0  # -0.0 -> 0.0, so that equal motions hash equal
    array.flags.writeable = False
    return array


def _first_non_finite_row(array: np.ndarray) -> int | None:
    bad = ~np.isfinite(array)
    if bad.ndim > 1:
        bad = bad.any(axis=tuple(range(1, bad.ndim)))
    rows = np.flatnonzero(bad)
    return int(rows[0]) if rows.size else None


def _check_factor(factor: float, axis: str) -> float:
    value = float(factor)
    if not math.isfinite(value):
        raise InvalidErrorMotionError(axis, f"scale factor must be finite, got {factor!r}")
    return value


@dataclass(frozen=True, eq=False)
class TableMotion(ErrorMotion):
    """Error motions tabulated at knots of the axis position, linearly interpolated.

    * Between two knots the motion is the straight line through them; its derivative is the slope
      of that segment. At an exact knot the derivative is that of the segment on the right of the
      knot (the first segment at the first knot); at the last knot of a non-periodic table it is
      that of the last segment, so that every position of the measured range [first, last] gets a
      slope from inside the table.
    * Non-periodic (linear axis): outside the table the end values are held with zero slope. A
      metrologist measures over the full travel, so this only matters beyond the travel.
    * Periodic (rotary axis, period 2π): the table covers at most one turn; between the last knot
      and the first knot + 2π the motion is interpolated across the wrap. A full-turn table, whose
      last position is the first + 2π, must repeat the first row's values in its last row.

    Args:
        axis: Axis letter (``"X"`` ... ``"C"``).
        positions: Knot positions, shape (K,), K ≥ 2, strictly increasing, [m] (linear axis) or
            [rad] (rotary axis).
        values: Six components at the knots, shape (K, 6) in COMPONENTS order, [m] and [rad].
        periodic: ``True`` for a rotary axis.

    Raises:
        InvalidErrorMotionError: If the table is malformed (shape, fewer than two rows, non-finite
            entries, positions not strictly increasing, more than one turn, a full turn whose end
            rows differ). ``row`` names the offending row when there is one.
    """

    axis: str
    positions: np.ndarray
    values: np.ndarray
    periodic: bool
    _knots: np.ndarray = field(init=False, repr=False)
    _knot_values: np.ndarray = field(init=False, repr=False)
    _slopes: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        axis = self.axis
        _check_axis_and_flag(axis, self.periodic)
        object.__setattr__(self, "periodic", bool(self.periodic))
        positions = _frozen_array(self.positions, axis, "positions")
        values = _frozen_array(self.values, axis, "values")
        if positions.ndim != 1 or positions.shape[0] < 2:
            raise InvalidErrorMotionError(
                axis, f"positions must have shape (K,) with K >= 2, got {positions.shape}"
            )
        count = positions.shape[0]
        if values.shape != (count, _NCOMP):
            raise InvalidErrorMotionError(
                axis, f"values must have shape ({count}, {_NCOMP}), got {values.shape}"
            )
        row = _first_non_finite_row(positions)
        if row is not None:
            raise InvalidErrorMotionError(axis, "position is not finite", row=row)
        row = _first_non_finite_row(values)
        if row is not None:
            raise InvalidErrorMotionError(axis, "value is not finite", row=row)
        unsorted = np.flatnonzero(np.diff(positions) <= 0.0)
        if unsorted.size:
            row = int(unsorted[0]) + 1
            raise InvalidErrorMotionError(
                axis,
                f"position {positions[row]!r} is not greater than the previous "
                f"{positions[row - 1]!r}",
                row=row,
                valid="positions strictly increasing",
            )
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "values", values)
        knots, knot_values = positions, values
        if self.periodic:
            knots, knot_values = _one_turn(axis, positions, values)
            ends = np.append(knots[1:], knots[0] + TWO_PI)
            end_values = np.vstack([knot_values[1:], knot_values[:1]])
        else:
            ends = knots[1:]
            end_values = knot_values[1:]
        lengths = ends - knots[: ends.shape[0]]
        slopes = (end_values - knot_values[: ends.shape[0]]) / lengths[:, None]
        for name, array in (("_knots", knots), ("_knot_values", knot_values), ("_slopes", slopes)):
            array = np.ascontiguousarray(array)
            array.flags.writeable = False
            object.__setattr__(self, name, array)

    def evaluate(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated values and segment slopes; see :meth:`ErrorMotion.evaluate`.

        Args:
            position: Axis positions, shape (N,), [m] or [rad].

        Returns:
            ``(values, derivatives)``, each (N, 6), [m]/[rad] and per [m]/[rad].
        """
        p = _as_positions(position)
        t = self._knots
        if self.periodic:
            u = t[0] + np.mod(p - t[0], TWO_PI)
            i = np.searchsorted(t, u, side="right") - 1
            np.clip(i, 0, t.shape[0] - 1, out=i)
            slopes = self._slopes[i]
            values = self._knot_values[i] + slopes * (u - t[i])[:, None]
            derivatives = slopes.copy()
        else:
            u = np.clip(p, t[0], t[-1])
            i = np.searchsorted(t, u, side="right") - 1
            np.clip(i, 0, t.shape[0] - 2, out=i)
            slopes = self._slopes[i]
            values = self._knot_values[i] + slopes * (u - t[i])[:, None]
            inside = (p >= t[0]) & (p <= t[-1])
            derivatives = slopes * inside[:, None]
        derivatives[np.isnan(p)] = np.nan
        return values, derivatives

    def scaled(self, factor: float) -> TableMotion:
        """The same table with every value multiplied by ``factor`` (dimensionless)."""
        return TableMotion(
            self.axis, self.positions, self.values * _check_factor(factor, self.axis), self.periodic
        )

    @property
    def is_zero(self) -> bool:
        """Whether every tabulated value is zero."""
        return not np.any(self.values)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TableMotion):
            return NotImplemented
        return (
            self.axis == other.axis
            and self.periodic == other.periodic
            and np.array_equal(self.positions, other.positions)
            and np.array_equal(self.values, other.values)
        )

    def __hash__(self) -> int:
        return hash(
            ("table", self.axis, self.periodic, self.positions.tobytes(), self.values.tobytes())
        )

    def __reduce__(self) -> tuple:
        # Rebuilt through the constructor: validated, read-only arrays after unpickling too.
        return (TableMotion, (self.axis, self.positions, self.values, self.periodic))


def _one_turn(
    axis: str, positions: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Knots of one period of a periodic table: the duplicate end row of a full turn dropped."""
    span = positions[-1] - positions[0]
    if span > TWO_PI * (1.0 + TURN_RTOL):
        row = int(np.flatnonzero(positions - positions[0] > TWO_PI * (1.0 + TURN_RTOL))[0])
        raise InvalidErrorMotionError(
            axis,
            f"a periodic table covers at most one turn; position {positions[row]!r} rad is more "
            f"than 2π after the first {positions[0]!r} rad",
            row=row,
            valid="positions within [p0, p0 + 2π]",
        )
    if span < TWO_PI * (1.0 - TURN_RTOL):
        return positions, values
    last = positions.shape[0] - 1
    if not np.allclose(values[last], values[0], rtol=WRAP_RTOL, atol=WRAP_ATOL):
        raise InvalidErrorMotionError(
            axis,
            "a full-turn table must end with the values of its first row "
            f"(its last position is the first + 2π): {values[last].tolist()} != "
            f"{values[0].tolist()}",
            row=last,
            valid="last row equal to the first row, or a table covering less than one turn",
        )
    return positions[:last], values[:last]


@dataclass(frozen=True, eq=False)
class PolynomialMotion(ErrorMotion):
    """Error motions as polynomials of the axis position.

    ``value[j](p) = Σ_k coefficients[j, k] p^k``, with the analytic derivative. Coefficients are
    in SI units per SI power of the position: [m/m^k] or [rad/m^k] for a linear axis, [m/rad^k] or
    [rad/rad^k] for a rotary one. Trailing all-zero columns (degrees) are dropped, so that equal
    polynomials compare equal.

    A periodic (rotary-axis) polynomial is evaluated at the principal angle of the position,
    reduced to [-π, π): it describes the error over one turn starting at -π. Unless
    ``value(-π) == value(π)`` it jumps at ±π; for a full-turn axis such as a rotary table prefer
    coefficients that close the turn, or a periodic :class:`TableMotion`.

    Args:
        axis: Axis letter (``"X"`` ... ``"C"``).
        coefficients: Shape (6, D+1), row j the coefficients c0, c1, ... of component j, SI.
        periodic: ``True`` for a rotary axis.

    Raises:
        InvalidErrorMotionError: If the shape is wrong or a coefficient is not finite.
    """

    axis: str
    coefficients: np.ndarray
    periodic: bool = False

    def __post_init__(self) -> None:
        axis = self.axis
        _check_axis_and_flag(axis, self.periodic)
        object.__setattr__(self, "periodic", bool(self.periodic))
        coefficients = _frozen_array(self.coefficients, axis, "coefficients")
        if coefficients.ndim != 2 or coefficients.shape[0] != _NCOMP or coefficients.shape[1] < 1:
            raise InvalidErrorMotionError(
                axis, f"coefficients must have shape (6, D+1), got {coefficients.shape}"
            )
        if not np.all(np.isfinite(coefficients)):
            raise InvalidErrorMotionError(axis, "coefficients must be finite")
        nonzero = np.flatnonzero(np.any(coefficients != 0.0, axis=0))
        degree = int(nonzero[-1]) if nonzero.size else 0
        coefficients = np.array(coefficients[:, : degree + 1])
        coefficients.flags.writeable = False
        object.__setattr__(self, "coefficients", coefficients)

    @property
    def degree(self) -> int:
        """Degree D of the polynomial (0 for a constant)."""
        return self.coefficients.shape[1] - 1

    def evaluate(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Polynomial values and analytic derivatives; see :meth:`ErrorMotion.evaluate`.

        Args:
            position: Axis positions, shape (N,), [m] or [rad].

        Returns:
            ``(values, derivatives)``, each (N, 6), [m]/[rad] and per [m]/[rad].
        """
        p = _as_positions(position)
        if self.periodic:
            p = np.mod(p + math.pi, TWO_PI) - math.pi
        c = self.coefficients
        x = p[:, None]
        values = np.empty((p.shape[0], _NCOMP))
        values[:] = c[:, -1]
        derivatives = np.zeros((p.shape[0], _NCOMP))
        for k in range(c.shape[1] - 2, -1, -1):
            # Horner for the value and, simultaneously, for the derivative.
            derivatives *= x
            derivatives += values
            values *= x
            values += c[:, k]
        return values, derivatives

    def scaled(self, factor: float) -> PolynomialMotion:
        """The same polynomial with every coefficient multiplied by ``factor`` (dimensionless)."""
        return PolynomialMotion(
            self.axis, self.coefficients * _check_factor(factor, self.axis), self.periodic
        )

    @property
    def is_zero(self) -> bool:
        """Whether every coefficient is zero."""
        return not np.any(self.coefficients)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PolynomialMotion):
            return NotImplemented
        return (
            self.axis == other.axis
            and self.periodic == other.periodic
            and np.array_equal(self.coefficients, other.coefficients)
        )

    def __hash__(self) -> int:
        return hash(("polynomial", self.axis, self.periodic, self.coefficients.tobytes()))

    def __reduce__(self) -> tuple:
        # Rebuilt through the constructor: validated, read-only arrays after unpickling too.
        return (PolynomialMotion, (self.axis, self.coefficients, self.periodic))
