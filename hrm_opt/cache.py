"""A disk cache of built CasADi functions, shared by every process of a user.

Building an optimiser's functions (symbolic graphs, derivatives, IPOPT's solver object)
costs seconds; evaluating them costs micro- to milliseconds. The functions depend only
on the robot and the formulation - never on one problem's obstacles, goal or weights,
which are parameters - so they are built once, serialised with CasADi's own serializer
and loaded by every later process (every ``hrm-opt solve``, every batch worker).

* **Where:** ``platformdirs.user_cache_dir("hrm_opt")/casadi`` (``~/.cache/hrm_opt/casadi``
  on Linux); ``HRM_OPT_CACHE_DIR`` sets another folder, ``HRM_OPT_CACHE=off`` disables
  the cache.
* **Key:** SHA-256 of the caller's key parts (robot sizes, node count, slot counts,
  settings), :data:`FORMAT_VERSION`, the package version and CasADi's version, so a
  changed formulation or library never loads a foreign function.
* **Safety:** an entry is one file, a JSON header line (key, SHA-256 of the payload,
  function names) and the payload; it is written to a temporary file and renamed into
  place, so concurrent writers leave one valid file. A truncated, foreign or corrupt entry
  is detected, rebuilt and reported in one warning line; a read-only or missing cache
  folder only means no cache. Never a crash, never a wrong function.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "FORMAT_VERSION",
    "CacheInfo",
    "cache_dir",
    "cached_functions",
    "cache_info",
    "clear_cache",
]

log = logging.getLogger(__name__)

#: Bumped whenever a cached formulation changes meaning (part of every key).
FORMAT_VERSION = "1"
_SUFFIX = ".casadi"


def cache_dir() -> Path | None:
    """The cache folder, or None when the cache is switched off (``HRM_OPT_CACHE=off``)."""
    if os.environ.get("HRM_OPT_CACHE", "").lower() in ("0", "off", "no", "false"):
        return None
    env = os.environ.get("HRM_OPT_CACHE_DIR")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("hrm_opt")) / "casadi"


def _key(parts) -> str:
    import casadi

    from hrm_opt._version import __version__

    text = json.dumps(
        {"parts": parts, "format": FORMAT_VERSION, "hrm_opt": __version__,
         "casadi": casadi.__version__},
        sort_keys=True, default=repr,
    )  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class CacheHit:
    """How a set of functions was obtained: ``"memory"``, ``"disk"`` or ``"built"``, and
    the seconds it took."""

    source: str
    seconds: float


_MEMORY: dict = {}


def cached_functions(
    label: str, parts, build: Callable[[], dict], what: str = ""
) -> tuple[dict, CacheHit]:
    """Functions for ``parts``: from this process, from disk, or ``build()`` (then saved).

    Parameters
    ----------
    label : str
        Short name of what is cached (``"nlp-hrm18-k9"``), in file names and messages.
    parts : JSON-serialisable
        Everything the functions depend on.
    build : callable
        ``build() -> {name: casadi.Function}``.
    what : str, optional
        What is built, for the log line a build announces itself with (``"building
        <what> (first use; cached in <folder>)"``, level INFO, logger ``hrm_opt.cache``;
        the command line prints it).

    Returns
    -------
    functions : dict of str to casadi.Function
    hit : CacheHit
    """
    import casadi as ca

    key = _key(parts)
    if key in _MEMORY:
        return _MEMORY[key], CacheHit("memory", 0.0)
    t0 = time.perf_counter()
    folder = cache_dir()
    path = folder / f"{label}-{key[:24]}{_SUFFIX}" if folder is not None else None
    if path is not None and path.is_file():
        fns = _load(path, key, ca)
        if fns is not None:
            _MEMORY[key] = fns
            return fns, CacheHit("disk", time.perf_counter() - t0)
    where = f"cached in {folder}" if folder is not None else "the cache is off"
    log.info("building %s (first use; %s) ...", what or label, where)
    fns = build()
    built = time.perf_counter() - t0
    log.info("built %s in %.1f s", what or label, built)
    if path is not None:
        _save(path, key, fns, ca)
    _MEMORY[key] = fns
    return fns, CacheHit("built", built)


def _load(path: Path, key: str, ca) -> dict | None:
    try:
        with open(path, "rb") as fh:
            header = json.loads(fh.readline().decode())
            payload = fh.read()
        if header.get("key") != key:
            raise ValueError("the entry belongs to another key")
        if hashlib.sha256(payload).hexdigest() != header.get("sha256"):
            raise ValueError("the payload does not match its hash (truncated or corrupt)")
        fns = ca.StringDeserializer(payload.decode()).unpack()
        names = header["names"]
        if len(fns) != len(names):
            raise ValueError("the entry holds a different number of functions")
        return dict(zip(names, fns, strict=True))
    except Exception as exc:  # any defect: rebuild, say so once
        log.warning("cache entry %s is unusable (%s); rebuilding it", path, exc)
        return None


def _save(path: Path, key: str, fns: dict, ca) -> None:
    try:
        names = list(fns)
        s = ca.StringSerializer()
        s.pack([fns[n] for n in names])
        payload = s.encode().encode()
        header = {"key": key, "sha256": hashlib.sha256(payload).hexdigest(), "names": names}
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(json.dumps(header).encode() + b"\n")
                fh.write(payload)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError as exc:  # a read-only or missing folder: no cache, no crash
        log.debug("not caching %s (%s)", path, exc)


@dataclass(frozen=True)
class CacheInfo:
    """The cache folder, its entries and their total size [bytes]."""

    folder: Path | None
    entries: int
    size_bytes: int


def cache_info() -> CacheInfo:
    """What is in the cache folder (no error if it does not exist)."""
    folder = cache_dir()
    if folder is None or not folder.is_dir():
        return CacheInfo(folder, 0, 0)
    files = [p for p in folder.glob(f"*{_SUFFIX}") if p.is_file()]
    return CacheInfo(folder, len(files), sum(p.stat().st_size for p in files))


def clear_cache() -> int:
    """Remove every entry (and stray temporary files); returns how many entries went.
    A missing folder is an empty cache."""
    folder = cache_dir()
    _MEMORY.clear()
    if folder is None or not folder.is_dir():
        return 0
    n = 0
    for p in list(folder.glob(f"*{_SUFFIX}")) + list(folder.glob(f"*{_SUFFIX}.*.tmp")):
        try:
            p.unlink()
            n += p.suffix == _SUFFIX
        except OSError:
            pass
    return n
