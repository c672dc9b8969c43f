"""Output files of the command line: checked before any work, never lost after it.

Every ``hrm-opt`` subcommand that writes a file (``--json``, ``--csv``, ``--npz``,
``--html``, ``--plot``, ``-o``, ``--db``) calls :func:`check_outputs` (one file) or
:func:`check_folder` (a folder it fills) before it starts working, so a missing
folder, a read-only folder or a path that is a folder costs one line and exit status 2,
not the result of a long solve. A folder is tested by a real write (a probe file made
and removed), so a read-only file system is seen also by root, for whom permission
bits do not count.

A write can still fail after the work (the folder removed meanwhile, a full disk):
:func:`save_output` then writes the same output to a fallback file, in the current
folder or else the temporary folder, and says where (:attr:`SavedOutput.message`).
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from hrm_opt.exceptions import BadInputError

__all__ = [
    "PLOT_FORMATS",
    "SavedOutput",
    "check_folder",
    "check_outputs",
    "check_writable",
    "probe_folder",
    "save_and_tell",
    "save_output",
]

#: File name endings matplotlib can write (``--plot``); a name without one is a PNG.
PLOT_FORMATS = ("eps", "jpeg", "jpg", "pdf", "pgf", "png", "ps", "raw", "rgba", "svg", "svgz",
                "tif", "tiff", "webp")  # fmt: skip


def probe_folder(folder: str | Path) -> OSError | None:
    """Try to create (and remove) a file in ``folder``; the error, or None if it can be.

    Parameters
    ----------
    folder : str or Path
        An existing folder.
    """
    try:
        fd, probe = tempfile.mkstemp(prefix=".hrm-opt-probe-", dir=folder)
    except OSError as exc:
        return exc
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:  # pragma: no cover - made it, cannot remove it: still writable
        pass
    return None


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _refuse(path, option: str, message: str) -> BadInputError:
    return BadInputError(message, source=str(path), field=option)


def check_writable(
    path: str | Path, option: str, formats: tuple[str, ...] = (), make_folder: bool = False
) -> Path:
    """Refuse an output file that cannot be written, before any work is done.

    Parameters
    ----------
    path : str or Path
        The file the option names.
    option : str
        The option, for the message (``"--json"``).
    formats : tuple of str, optional
        Accepted name endings without the dot (e.g. :data:`PLOT_FORMATS`); a name
        without an ending is accepted too.
    make_folder : bool
        The caller creates a missing folder: accept one that can be created
        (:func:`check_folder`).

    Returns
    -------
    Path

    Raises
    ------
    BadInputError
        One line naming the option and the path: an empty name, a path that is a
        folder, a folder that does not exist or is not a folder, a folder no file can
        be created in (read-only, no permission), an existing file that cannot be
        overwritten, or an ending not in ``formats``.
    """
    text = str(path)
    if not text.strip():
        raise _refuse("''", option, "empty file name")
    p = Path(text)
    if p.is_dir():
        raise _refuse(p, option, "is a folder; give a file name")
    suffix = p.suffix[1:].lower()
    if formats and suffix and suffix not in formats:
        raise _refuse(p, option, f"cannot write .{suffix} files; valid: {', '.join(formats)}")
    folder = p.parent
    if not folder.exists() and make_folder:
        check_folder(folder, option)
        return p
    if not folder.exists():
        raise _refuse(p, option, f"the folder '{folder}' does not exist")
    if not folder.is_dir():
        raise _refuse(p, option, f"'{folder}' is a file, not a folder")
    if p.exists() or p.is_symlink():
        try:
            os.close(os.open(p, os.O_WRONLY | os.O_NONBLOCK))  # no truncation
        except OSError as exc:
            raise _refuse(p, option, f"cannot overwrite the file ({_why(exc)})") from None
    error = probe_folder(folder)
    if error is not None:
        raise _refuse(p, option, f"cannot write in the folder '{folder}' ({_why(error)})")
    return p


def check_outputs(
    outputs: Mapping[str, str | Path | None], formats: Mapping[str, tuple[str, ...]] | None = None
) -> dict[str, Path]:
    """:func:`check_writable` for each ``{option: path}`` given (None: not asked for).

    Two options naming the same file are refused too (one would overwrite the other).

    Parameters
    ----------
    outputs : mapping of str to path or None
    formats : mapping of str to tuple of str, optional
        Accepted endings per option (see :func:`check_writable`).

    Returns
    -------
    dict
        ``{option: Path}`` of the outputs asked for.
    """
    formats = formats or {}
    out: dict[str, Path] = {}
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        if path is None:
            continue
        p = check_writable(path, option, formats.get(option, ()))
        key = Path(os.path.abspath(p))
        if key in seen:
            raise _refuse(p, option, f"{seen[key]} writes to the same file")
        seen[key] = option
        out[option] = p
    return out


def check_folder(path: str | Path, option: str) -> Path:
    """Refuse a folder to write files into that is a file or cannot be made or written.

    A missing folder is fine when it can be created (its nearest existing parent is
    a writable folder); nothing is created here.

    Raises
    ------
    BadInputError
        One line naming the option and the path.
    """
    text = str(path)
    if not text.strip():
        raise _refuse("''", option, "empty folder name")
    p = Path(text)
    existing = p
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise _refuse(p, option, f"'{existing}' is a file, not a folder")
    error = probe_folder(existing)
    if error is not None:
        raise _refuse(p, option, f"cannot write in the folder '{existing}' ({_why(error)})")
    return p


@dataclass(frozen=True)
class SavedOutput:
    """Where :func:`save_output` put an output.

    Attributes
    ----------
    option : str
    wanted : Path
        The file the option named.
    path : Path or None
        The file written: ``wanted``, a fallback, or None when neither could be.
    error : str
        Why ``wanted`` could not be written (empty when it was).
    """

    option: str
    wanted: Path
    path: Path | None
    error: str = ""

    @property
    def ok(self) -> bool:
        """True when the output is where the option asked for it."""
        return not self.error

    @property
    def message(self) -> str:
        """One line for the user when not :attr:`ok`."""
        if self.ok:
            return ""
        head = f"{self.option} {self.wanted}: not written ({self.error})"
        if self.path is None:
            return f"{head}, and no fallback file could be written either"
        return f"{head}; saved as {self.path} instead"


def _fallback_name(wanted: Path, option: str, suffix: str) -> str:
    stamp = time.strftime("%Y%m%dT%H%M%S")
    if wanted.name and not wanted.is_dir() and wanted.suffix:
        stem, suffix = wanted.stem, wanted.suffix
    else:
        stem = wanted.name or option.lstrip("-")
    return f"{stem}-saved-{stamp}-{os.getpid()}{suffix}"


def save_output(
    path: str | Path, option: str, write: Callable[[Path], object], suffix: str = ""
) -> SavedOutput:
    """Write an output with ``write(path)``; if that fails, to a fallback file.

    Parameters
    ----------
    path : str or Path
        The file the option names.
    option : str
        The option, for the message.
    write : callable
        ``write(target)`` writes the output to the file ``target`` (an ``OSError`` is
        a failed write; anything else is a bug and propagates).
    suffix : str
        Name ending of a fallback file when ``path`` has none (``".json"``).

    Returns
    -------
    SavedOutput
        The fallback is in the current folder, or else the temporary folder, named
        ``<stem>-saved-<time>-<pid><suffix>``.
    """
    wanted = Path(path)
    try:
        write(wanted)
        return SavedOutput(option, wanted, wanted)
    except OSError as exc:
        error = _why(exc)
    name = _fallback_name(wanted, option, suffix)
    try:
        folders = [Path.cwd()]
    except OSError:  # the current folder was removed
        folders = []
    for folder in [*folders, Path(tempfile.gettempdir())]:
        target = folder / name
        if target.resolve() == wanted.resolve():
            continue
        try:
            write(target)
            return SavedOutput(option, wanted, target, error)
        except OSError:
            continue
    return SavedOutput(option, wanted, None, error)


def save_and_tell(
    path: str | Path, option: str, write: Callable[[Path], object], suffix: str = ""
) -> SavedOutput:
    """:func:`save_output`, and its :attr:`~SavedOutput.message` on stderr when the
    output is not where the option asked for it (``hrm-opt: error: ...``)."""
    import sys

    saved = save_output(path, option, write, suffix)
    if not saved.ok:
        print(f"hrm-opt: error: {saved.message}", file=sys.stderr, flush=True)
    return saved
