"""Exceptions of machtool.

Every error raised for bad user input derives from :class:`MachtoolError`. Subclasses carry the
data a caller needs to act on (the file, the entry or line, what would have been valid) and render
it in their message, so that the command line can print ``str(error)`` and nothing else.
"""

from __future__ import annotations


def _rebuild(cls: type, message: str, state: dict) -> MachtoolError:
    error = cls.__new__(cls)
    Exception.__init__(error, message)
    error.__dict__.update(state)
    return error


def explained(message: str, valid: str | None) -> str:
    """``message``, followed by what would have been valid when known."""
    return f"{message} (valid: {valid})" if valid else message


class MachtoolError(Exception):
    """Root of every machtool error.

    Errors pickle with their attributes (they cross process boundaries when a program is
    compensated by worker processes).
    """

    def __reduce__(self) -> tuple:
        return (_rebuild, (type(self), str(self), dict(self.__dict__)))


class ErrorFileError(MachtoolError):
    """An error-parameter file is invalid.

    Attributes:
        file: Path of the file (or ``"<string>"``).
        entry: The entry that is wrong, e.g. ``"link_errors.EX0Q"``.
        reason: What is wrong.
        valid: What would have been valid, or ``None``.
    """

    def __init__(self, file: str, entry: str, reason: str, valid: str | None = None) -> None:
        self.file = str(file)
        self.entry = entry
        self.reason = reason
        self.valid = valid
        super().__init__(explained(f"{self.file}: {entry}: {reason}", valid))


class UnknownErrorNameError(MachtoolError):
    """A name is not an ISO 230-1 error parameter of the catalogue (or not of this machine).

    Attributes:
        name: The name given.
        valid: Description of valid names.
    """

    def __init__(self, name: str, valid: str) -> None:
        self.name = name
        self.valid = valid
        super().__init__(f"unknown error parameter {name!r} (valid: {valid})")


class MachineDescriptionError(MachtoolError):
    """A machine file (xacro / URDF) cannot be used.

    Attributes:
        file: Path of the machine file.
        reason: What is wrong.
        valid: What would have been valid, or ``None``.
    """

    def __init__(self, file: str, reason: str, valid: str | None = None) -> None:
        self.file = str(file)
        self.reason = reason
        self.valid = valid
        super().__init__(explained(f"{self.file}: {reason}", valid))


class AxisValueError(MachtoolError):
    """An axis command is malformed or not finite.

    Attributes:
        text: The text or value given.
        reason: What is wrong.
    """

    def __init__(self, text: str, reason: str) -> None:
        self.text = text
        self.reason = reason
        super().__init__(f"{text!r}: {reason}")


class GcodeError(MachtoolError):
    """A G-code block cannot be read or written safely.

    Attributes:
        file: Path of the program (or ``"<string>"``).
        line: 1-based source line number.
        text: The source line, without its line ending.
        reason: What is wrong.
    """

    def __init__(self, file: str, line: int, text: str, reason: str) -> None:
        self.file = str(file)
        self.line = line
        self.text = text
        self.reason = reason
        super().__init__(f"{self.file}:{line}: {reason}: {text.strip()!r}")


class UnsupportedBlockError(GcodeError):
    """A block uses a feature that cannot be interpreted safely (macros, subroutines, canned
    cycles, tilted planes, ...). ``--passthrough-unknown`` copies such blocks unchanged."""


class CompensationError(MachtoolError):
    """A compensated value would be unsafe (NaN, outside axis limits, too large a correction).

    Attributes:
        line: 1-based source line number of the block (``None`` outside a program).
        reason: What is wrong.
        valid: What would have been valid, or ``None``.
    """

    def __init__(self, line: int | None, reason: str, valid: str | None = None) -> None:
        self.line = line
        self.reason = reason
        self.valid = valid
        where = f"line {line}: " if line is not None else ""
        message = f"{where}{reason}"
        if valid:
            message += f" ({valid})"
        super().__init__(message)


class OutputFileError(MachtoolError):
    """An output file cannot be written.

    Attributes:
        file: The output path.
        reason: What is wrong.
    """

    def __init__(self, file: str, reason: str) -> None:
        self.file = str(file)
        self.reason = reason
        super().__init__(f"{self.file}: cannot write the output: {reason}")


class OptionalDependencyError(MachtoolError):
    """An optional extra is needed and not installed.

    Attributes:
        package: The missing import.
        extra: The pip extra that installs it.
    """

    def __init__(self, package: str, extra: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f"{package} is needed for this feature: pip install 'machtool[{extra}]'"
        )
