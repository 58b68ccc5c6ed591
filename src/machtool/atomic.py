"""Atomic output files: written to a temporary file beside the target, renamed when complete.

A reader of the target sees the old file or the complete new one, never a half-written one; a
failure (an exception in the ``with`` body, a full disk) leaves the target as it was and no
temporary file behind.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from machtool.exceptions import OutputFileError


@contextlib.contextmanager
def atomic_text_file(path: str | os.PathLike[str], *, newline: str | None = None,
                     encoding: str = "utf-8") -> Iterator[TextIO]:
    """Open a text file for writing, atomically.

    Args:
        path: The target file.
        newline: As for :func:`open` (``""`` writes line endings as given).
        encoding: Text encoding.

    Yields:
        The stream to write; the target is replaced when the ``with`` block ends without error.

    Raises:
        OutputFileError: If the target is a directory, or the file cannot be created, written
            or renamed into place.
    """
    target = Path(os.fspath(path))
    if target.is_dir():
        raise OutputFileError(str(target), "it is a directory; give a file name")
    temporary = target.with_name(f".{target.name}.{uuid.uuid4().hex}.tmp")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        # os.open applies the umask: the file gets the usual permissions (mkstemp's are 0600).
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as error:
        raise OutputFileError(str(target), error.strerror or str(error)) from error
    done = False
    try:
        with os.fdopen(descriptor, "w", encoding=encoding, newline=newline) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        try:
            os.replace(temporary, target)
        except OSError as error:
            raise OutputFileError(str(target), error.strerror or str(error)) from error
        done = True
    except OSError as error:
        raise OutputFileError(str(target), error.strerror or str(error)) from error
    finally:
        if not done:
            temporary.unlink(missing_ok=True)
