"""Writing files whole or not at all.

:func:`atomic_write` writes into a temporary file next to the target (a unique name,
so two writers never share it) and renames it into place, so a reader never sees half
a file and a failed write leaves the previous file as it was. The temporary file is
removed whatever happens: a full disk, a target that is a folder, an exception of the
writer.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_write", "atomic_write_text"]

# the process's umask, read once (reading it means setting it, which is not thread-safe)
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """Write a file by ``write(fh)`` on a temporary file, then rename it to ``path``.

    Parameters
    ----------
    path : str or Path
        The target file; its folder must exist.
    write : callable
        ``write(fh)`` with ``fh`` a binary file object open for writing.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        The folder is missing or not writable, ``path`` is a folder, the disk is full;
        the target is unchanged and no temporary file is left.
    """
    path = Path(path)
    if path.is_dir():  # os.replace would fail after the whole write
        raise IsADirectoryError(21, "Is a directory", str(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        if path.exists():  # keep the permissions of the file it replaces
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        else:  # mkstemp makes it 0600; a new file gets what open() would give it
            os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
    return path


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """:func:`atomic_write` of a text (UTF-8 by default)."""
    data = text.encode(encoding)
    return atomic_write(path, lambda fh: fh.write(data))
