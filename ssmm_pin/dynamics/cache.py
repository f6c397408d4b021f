"""The on-disk cache of generated code: bounded, least-recently-used first out, and safe when
several processes build the same entry at once.

Entries are the compiled libraries (``codegen/*.so``), the symbolic functions of a model
(``symbolic/<key>/``), the parametric functions of a structure (``parametric/<key>/``) and
composed URDFs (``arms/*.urdf``) and the 3D pages' decimated meshes (``page_meshes/*.npz``) under
:func:`cache_root`. An entry's
modification time is its last use (:func:`touch`). After a build, :func:`enforce_limit` removes the
least recently used entries until the cache is below ``$SSMM_PIN_CACHE_MAX_MB`` (default
:data:`DEFAULT_LIMIT_MB`); a process that has a library loaded keeps using it (Linux unlinks the
file, not the mapping). A build holds an exclusive lock on its entry (``<entry>.lock``,
``fcntl.flock``): a second process that wants the same entry waits and then loads the first one's
result instead of compiling again; results are written to a temporary path and renamed.

A compiled library has a manifest beside it (``<entry>.manifest.json``): the optimization level it
was built at and the one intended (they differ after a fallback), the compiler, CasADi's version
and the library's SHA-256. :mod:`ssmm_pin.dynamics.codegen` checks it at every use and rebuilds an
entry that does not match (see :func:`ssmm_pin.dynamics.codegen.compiled`).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

from ssmm_pin.errors import SsmmError
from ssmm_pin.files import cache_root  # the folder (model/ caches composed URDFs there too)

#: Default size limit of the cache [MB].
DEFAULT_LIMIT_MB = 2048.0
#: The cache's parts, each a folder of entries.
PARTS = ("codegen", "symbolic", "parametric", "arms", "page_meshes")
#: Suffix of an entry's manifest (beside the entry; not an entry of its own).
MANIFEST_SUFFIX = ".manifest.json"


def limit_bytes() -> int:
    """The size limit from ``$SSMM_PIN_CACHE_MAX_MB`` (a named error for a bad value)."""
    raw = os.environ.get("SSMM_PIN_CACHE_MAX_MB", str(DEFAULT_LIMIT_MB))
    try:
        mb = float(raw)
    except ValueError:
        mb = float("nan")
    if not mb > 0:
        raise SsmmError(f"$SSMM_PIN_CACHE_MAX_MB must be a size in MB > 0, got {raw!r}")
    return int(mb * 1e6)


@contextlib.contextmanager
def entry_lock(entry: Path) -> Iterator[None]:
    """Hold the exclusive lock of ``entry`` (blocks while another process or thread holds it).

    Yields:
        Nothing; the lock is held until the block ends.
    """
    entry.parent.mkdir(parents=True, exist_ok=True)
    with open(entry.with_name(entry.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextlib.contextmanager
def entry_lock_now(entry: Path) -> Iterator[bool]:
    """Hold the exclusive lock of ``entry`` if it is free: yields whether it was (never blocks)."""
    entry.parent.mkdir(parents=True, exist_ok=True)
    with open(entry.with_name(entry.name + ".lock"), "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def touch(entry: Path) -> None:
    """Record a use of ``entry`` (its modification time)."""
    with contextlib.suppress(OSError):
        os.utime(entry)


def manifest_path(entry: Path) -> Path:
    """Where ``entry``'s manifest is."""
    return entry.with_name(entry.name + MANIFEST_SUFFIX)


def read_manifest(entry: Path) -> dict | None:
    """``entry``'s manifest, or None when it is missing or unreadable."""
    try:
        data = json.loads(manifest_path(entry).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_manifest(entry: Path, data: dict) -> None:
    """Write ``entry``'s manifest (temporary file, then rename)."""
    path = manifest_path(entry)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's content (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def entries() -> list[dict]:
    """Every cache entry: part, path, size [bytes] and last use [s since the epoch], oldest first."""
    out = []
    for part in PARTS:
        folder = cache_root() / part
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            if path.name.startswith(".") or path.suffix in (".lock", ".log") or path.name.endswith(MANIFEST_SUFFIX):
                continue
            with contextlib.suppress(OSError):
                e = {"part": part, "path": path, "size": _size(path), "last_use": path.stat().st_mtime}
                manifest = read_manifest(path) if part == "codegen" else None
                if manifest:
                    e["level"], e["intended"] = manifest.get("level"), manifest.get("intended")
                out.append(e)
    return sorted(out, key=lambda e: e["last_use"])


def log_build(part: str, name: str, seconds: float) -> None:
    """One line in ``<part>/build.log`` per build (when, what, how long, which process)."""
    folder = cache_root() / part
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "build.log", "a") as fh:
        fh.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {name} {seconds:.2f}s pid={os.getpid()}\n")


def enforce_limit(keep: tuple[Path, ...] = ()) -> list[Path]:
    """Remove the least recently used entries (never those in ``keep``) until the cache is within
    :func:`limit_bytes`; returns the removed paths.

    Returns:
        The paths of the removed entries, least recently used first.
    """
    limit = limit_bytes()
    items = entries()
    total = sum(e["size"] for e in items)
    removed = []
    kept = {Path(k).resolve() for k in keep}
    for e in items:
        if total <= limit:
            break
        if e["path"].resolve() in kept:
            continue
        with entry_lock(e["path"]):
            if e["path"].is_dir():
                shutil.rmtree(e["path"], ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    e["path"].unlink()
            with contextlib.suppress(OSError):
                manifest_path(e["path"]).unlink()
        total -= e["size"]
        removed.append(e["path"])
    return removed


def info() -> dict:
    """Where the cache is, its limit, per part the entries and their size, and the libraries
    built at a fallback level (``fallbacks``: path, level, intended level).

    Returns:
        A dict of ``root``, ``limit_bytes``, ``bytes``, ``parts`` (per part ``entries`` and
        ``bytes``), ``oldest`` and ``newest`` (entry paths, or None) and ``fallbacks``.
    """
    items = entries()
    parts = {p: {"entries": 0, "bytes": 0} for p in PARTS}
    for e in items:
        parts[e["part"]]["entries"] += 1
        parts[e["part"]]["bytes"] += e["size"]
    return {
        "root": str(cache_root()),
        "limit_bytes": limit_bytes(),
        "bytes": sum(e["size"] for e in items),
        "parts": parts,
        "oldest": str(items[0]["path"]) if items else None,
        "newest": str(items[-1]["path"]) if items else None,
        "fallbacks": [
            {"path": str(e["path"]), "level": e["level"], "intended": e["intended"]}
            for e in items
            if e.get("level") and e.get("level") != e.get("intended")
        ],
    }


def clear() -> int:
    """Remove every entry (and the locks and logs); returns how many entries there were.

    Returns:
        The number of entries removed.
    """
    n = len(entries())
    for part in PARTS:
        shutil.rmtree(cache_root() / part, ignore_errors=True)
    return n
