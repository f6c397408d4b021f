"""Files and folders written whole or not at all: results, generated code, caches."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def cache_root() -> Path:
    """Folder of ssmm_pin's on-disk caches (``$SSMM_PIN_CACHE`` or ``~/.cache/ssmm_pin``)."""
    return Path(os.environ.get("SSMM_PIN_CACHE", Path.home() / ".cache" / "ssmm_pin"))


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file beside it, then rename (a reader never
    sees half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove_stale(folder: Path) -> None:
    """Remove the hidden temporary folders of ``folder`` left by processes that died (killed
    mid-save): their names carry the writer's pid."""
    mine = re.compile(rf"\.{re.escape(folder.name)}-(\d+)-[a-z0-9_]+(-old)?")
    for old in folder.parent.glob(f".{folder.name}-*"):
        m = mine.fullmatch(old.name)
        if m and int(m[1]) != os.getpid() and not _alive(int(m[1])):
            shutil.rmtree(old, ignore_errors=True)


@contextmanager
def atomic_folder(folder: str | Path) -> Iterator[Path]:
    """A temporary folder beside ``folder`` to write into; on success it replaces ``folder``
    (rename), on an error it is removed and ``folder`` is left as it was.

    A process killed at any instant leaves ``folder`` complete (old or new) or absent, never half
    written: an old ``folder`` is first renamed away, then the new one renamed into place, and
    only then is the old one removed. What a killed process left (hidden ``.<name>-<pid>-*``
    folders) is removed by the next write of ``folder``.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(folder)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-{os.getpid()}-", dir=folder.parent))
    trash = tmp.with_name(tmp.name + "-old")
    try:
        yield tmp
        if folder.exists():
            folder.rename(trash)
        tmp.rename(folder)
    finally:
        for leftover in (tmp, trash):
            if leftover.exists():
                shutil.rmtree(leftover, ignore_errors=True)
