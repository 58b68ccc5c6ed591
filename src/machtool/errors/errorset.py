"""A set of geometric errors of one machine: link errors and error motions, in SI units."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from machtool.errors.catalogue import (
    AXES,
    ErrorKind,
    is_rotary_axis,
    link_error_names,
    name_forms,
    parse_error_name,
)
from machtool.errors.motions import ErrorMotion
from machtool.exceptions import MachtoolError, UnknownErrorNameError, explained


class InvalidErrorSetError(MachtoolError):
    """An error set is inconsistent, or does not fit a machine.

    Attributes:
        entry: The entry concerned, e.g. ``"link_errors.EXX"`` or ``"error_motions.C"``.
        reason: What is wrong.
        valid: What would have been valid, or ``None``.
    """

    def __init__(self, entry: str, reason: str, valid: str | None = None) -> None:
        self.entry = entry
        self.reason = reason
        self.valid = valid
        super().__init__(explained(f"{entry}: {reason}", valid))


def _empty() -> Mapping:
    return MappingProxyType({})


@dataclass(frozen=True)
class ErrorSet:
    """Link errors and error motions of one machine, in SI units.

    The mappings are copied into read-only mappings at construction; link-error names are
    canonicalised (``XOC`` → ``EX0C``), error-motion axes upper-cased.

    Attributes:
        link_errors: Canonical link-error name → value, [m] for translations (``EX0C``), [rad]
            for rotations (``EB0Z``). Absent names are zero.
        error_motions: Axis letter → error motion of that axis (SI, see
            :mod:`machtool.errors.motions`).
        source: Where the set comes from (file path), for messages; not part of equality.

    Raises:
        UnknownErrorNameError: If a name is not in the catalogue.
        InvalidErrorSetError: If a name is an error motion, two names are aliases of the same
            error, a value is not a finite number, or a motion is filed under another axis.
    """

    link_errors: Mapping[str, float] = field(default_factory=_empty)
    error_motions: Mapping[str, ErrorMotion] = field(default_factory=_empty)
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        links = _canonical_links(self.link_errors)
        object.__setattr__(self, "link_errors", MappingProxyType(links))
        object.__setattr__(
            self, "error_motions", MappingProxyType(_canonical_motions(self.error_motions))
        )
        if self.source is not None:
            object.__setattr__(self, "source", os.fspath(self.source))

    def __hash__(self) -> int:
        return hash((frozenset(self.link_errors.items()), frozenset(self.error_motions.items())))

    def __reduce__(self) -> tuple:
        # mappingproxy does not pickle; rebuild from plain dicts (sets cross process boundaries).
        return (
            ErrorSet, (dict(self.link_errors), dict(self.error_motions), self.source)
        )

    @classmethod
    def zero(cls) -> ErrorSet:
        """The error-free (nominal) machine: no link errors, no error motions."""
        return cls()

    @classmethod
    def random(
        cls,
        names: Sequence[str],
        rng: np.random.Generator,
        length_scale: float = 50e-6,
        angle_scale: float = 50e-6,
    ) -> ErrorSet:
        """Random link errors, normally distributed (for tests and sensitivity studies).

        Args:
            names: Link-error names (aliases accepted).
            rng: Random generator.
            length_scale: Standard deviation of translations [m].
            angle_scale: Standard deviation of rotations [rad].

        Returns:
            A set with one value per name.

        Raises:
            UnknownErrorNameError: If a name is not in the catalogue.
            InvalidErrorSetError: If a name is an error motion or repeated.
        """
        parameters = [parse_error_name(name) for name in names]
        scales = np.array([length_scale if p.quantity == "length" else angle_scale
                           for p in parameters])
        values = rng.normal(0.0, 1.0, size=len(parameters)) * scales
        return cls(link_errors=dict(zip(names, values.tolist(), strict=True)))

    def link_vector(self, axis: str) -> np.ndarray:
        """The six link errors of an axis.

        Args:
            axis: Axis letter (case-insensitive).

        Returns:
            Shape (6,), ``[EX0K, EY0K, EZ0K, EA0K, EB0K, EC0K]``: [m] then [rad]; zeros for
            absent errors. A new array.
        """
        return np.array([self.link_errors.get(name, 0.0) for name in link_error_names(axis)])

    def value(self, name: str) -> float:
        """The value of one link error.

        Args:
            name: Link-error name or alias.

        Returns:
            The value, [m] or [rad]; 0.0 if absent.

        Raises:
            UnknownErrorNameError: If the name is not in the catalogue.
            InvalidErrorSetError: If the name is an error motion (which has no single value).
        """
        parameter = parse_error_name(name)
        if parameter.kind is not ErrorKind.LINK:
            raise InvalidErrorSetError(
                parameter.name,
                "is an error motion, a function of the axis position",
                valid=f"a link-error name, or error_motions[{parameter.axis!r}].evaluate",
            )
        return self.link_errors.get(parameter.name, 0.0)

    def with_link_errors(self, values: Mapping[str, float]) -> ErrorSet:
        """A new set with some link errors added or replaced.

        Args:
            values: Name (aliases accepted) → value, [m] or [rad]. These replace existing values
                of the same error; the others and the error motions are kept.

        Returns:
            The new set.
        """
        merged = dict(self.link_errors)
        merged.update(_canonical_links(values))
        return ErrorSet(link_errors=merged, error_motions=self.error_motions, source=self.source)

    def scaled(self, factor: float) -> ErrorSet:
        """Every error (link errors and error motions) multiplied by ``factor``.

        Args:
            factor: Dimensionless, finite (e.g. 0 for the nominal machine, 1000 to magnify).

        Returns:
            The new set.
        """
        value = _finite(factor, "factor")
        return ErrorSet(
            link_errors={name: v * value for name, v in self.link_errors.items()},
            error_motions={axis: m.scaled(value) for axis, m in self.error_motions.items()},
            source=self.source,
        )

    def axes(self) -> frozenset[str]:
        """The axis letters referenced by a link error or an error motion."""
        letters = {parse_error_name(name).axis for name in self.link_errors}
        return frozenset(letters | set(self.error_motions))

    @property
    def is_zero(self) -> bool:
        """Whether every link error is zero and every error motion identically zero."""
        return all(v == 0.0 for v in self.link_errors.values()) and all(
            m.is_zero for m in self.error_motions.values()
        )

    def check_axes(self, axes: Sequence[str], rotary: Mapping[str, bool]) -> None:
        """Check that the set fits a machine.

        Args:
            axes: Axis letters of the machine (case-insensitive).
            rotary: Axis letter → ``True`` if the axis is rotary. An axis missing here is taken
                by its ISO 841 letter (A, B, C rotary).

        Raises:
            UnknownErrorNameError: If a link error or an error motion refers to an axis the
                machine lacks (``name`` is the link-error name or ``"error_motions.<axis>"``).
            InvalidErrorSetError: If a motion's ``periodic`` flag disagrees with the axis kind.
        """
        machine = tuple(a.upper() for a in axes)
        kinds = {str(k).upper(): bool(v) for k, v in rotary.items()}
        for name in self.link_errors:
            axis = parse_error_name(name).axis
            if axis not in machine:
                raise UnknownErrorNameError(
                    name, f"axis {axis} is not an axis of this machine; " + name_forms(machine)
                )
        for axis, motion in self.error_motions.items():
            if axis not in machine:
                raise UnknownErrorNameError(
                    f"error_motions.{axis}",
                    "error motions of the machine's axes " + ", ".join(machine),
                )
            is_rotary = kinds.get(axis, is_rotary_axis(axis))
            if motion.periodic != is_rotary:
                have = "periodic (rotary)" if motion.periodic else "non-periodic (linear)"
                want = "rotary" if is_rotary else "linear"
                raise InvalidErrorSetError(
                    f"error_motions.{axis}",
                    f"the motion is {have} but axis {axis} of the machine is {want}",
                    valid="periodic motions on rotary axes, non-periodic on linear axes",
                )


def _finite(value: object, entry: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidErrorSetError(entry, f"{value!r} is not a number", valid="a finite number")
    number = float(value)
    if not math.isfinite(number):
        raise InvalidErrorSetError(entry, f"{value!r} is not finite", valid="a finite number")
    return number


def _canonical_links(values: Mapping[str, float]) -> dict[str, float]:
    if not isinstance(values, Mapping):
        raise InvalidErrorSetError(
            "link_errors", f"expected a mapping name -> value, got {type(values).__name__}"
        )
    result: dict[str, float] = {}
    given: dict[str, str] = {}
    for name, value in values.items():
        parameter = parse_error_name(name)
        if parameter.kind is not ErrorKind.LINK:
            raise InvalidErrorSetError(
                f"link_errors.{name}",
                "is an error motion (position dependent), not a link error",
                valid=f"error_motions[{parameter.axis!r}]",
            )
        if parameter.name in result:
            raise InvalidErrorSetError(
                f"link_errors.{name}",
                f"{name!r} and {given[parameter.name]!r} are the same error {parameter.name}",
            )
        result[parameter.name] = _finite(value, f"link_errors.{name}")
        given[parameter.name] = str(name)
    return result


def _canonical_motions(motions: Mapping[str, ErrorMotion]) -> dict[str, ErrorMotion]:
    if not isinstance(motions, Mapping):
        raise InvalidErrorSetError(
            "error_motions", f"expected a mapping axis -> motion, got {type(motions).__name__}"
        )
    result: dict[str, ErrorMotion] = {}
    for key, motion in motions.items():
        axis = key.upper() if isinstance(key, str) else key
        if axis not in AXES:
            raise InvalidErrorSetError(
                f"error_motions.{key}", "not an axis letter", valid=", ".join(AXES)
            )
        if axis in result:
            raise InvalidErrorSetError(f"error_motions.{key}", f"axis {axis} given twice")
        if not isinstance(motion, ErrorMotion):
            raise InvalidErrorSetError(
                f"error_motions.{key}",
                f"expected an ErrorMotion, got {type(motion).__name__}",
            )
        if motion.axis != axis:
            raise InvalidErrorSetError(
                f"error_motions.{key}",
                f"the motion is that of axis {motion.axis}",
                valid=f"a motion with axis {axis!r}",
            )
        result[axis] = motion
    return result
