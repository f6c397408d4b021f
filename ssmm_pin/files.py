"""Files and folders written whole or not at all (results, generated code, caches), and the
tables a user or a run wrote read back (TOML, CSV)."""

from __future__ import annotations

import csv
import io
import os
import re
import secrets
import shutil
import sys
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from ssmm_pin.errors import OutputFolderError, ScenarioError

#: The file that marks a folder as ssmm-pin's output (a run, a comparison, a sweep, a tune); its
#: text names the kind. A run folder of an older ssmm-pin is known by its ``metadata.json``.
MARKER = ".ssmm-pin"


def cache_root() -> Path:
    """Folder of ssmm_pin's on-disk caches (``$SSMM_PIN_CACHE`` or ``~/.cache/ssmm_pin``).

    Returns:
        The folder's path (not created here).
    """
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


def write_csv(path: str | Path, rows: Iterable[Mapping], columns: Sequence[str]) -> Path:
    """``rows`` as the CSV table ``path`` of ``columns`` (a row's missing value is an empty cell;
    its other keys are left out), in their order, written whole (:func:`write_text_atomic`)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns))
    writer.writeheader()
    for row in rows:
        writer.writerow({c: row.get(c, "") for c in columns})
    return write_text_atomic(path, buf.getvalue())


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """The rows of the CSV table ``path`` (column -> text), none when there is no such file."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def read_toml(path: str | Path, where: str, kind: str) -> dict:
    """The tables of the TOML file ``path`` a user gave.

    Args:
        path: the file.
        where: how the message names it (e.g. ``"--gains gains.toml"``).
        kind: what it is, for the message (e.g. ``"a gains file"``).

    Raises:
        ScenarioError: it cannot be read, is not text or is not valid TOML (the message says which).
    """
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"{where}: cannot read it ({exc})") from exc
    except UnicodeDecodeError:
        raise ScenarioError(f"{where}: not a text file ({kind} is TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML ({exc})") from exc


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


def is_output_folder(folder: str | Path) -> bool:
    """Whether ``folder`` is a folder ssmm-pin wrote: it holds :data:`MARKER` (or a run
    folder's ``metadata.json``)."""
    folder = Path(folder)
    return folder.is_dir() and ((folder / MARKER).is_file() or (folder / "metadata.json").is_file())


def output_kind(folder: str | Path) -> str:
    """The kind :data:`MARKER` names in ``folder`` ("run", "comparison", "sweep", "tune"), "run"
    for an older run folder, "" for a folder that is not ssmm-pin's."""
    folder = Path(folder)
    if (folder / MARKER).is_file():
        return (folder / MARKER).read_text().strip()
    return "run" if (folder / "metadata.json").is_file() else ""


def mark_output(folder: Path, kind: str) -> None:
    """Mark ``folder`` as ssmm-pin's output of ``kind`` (:data:`MARKER`)."""
    (folder / MARKER).write_text(kind + "\n")


def _is_empty_folder(folder: Path) -> bool:
    return folder.is_dir() and not any(folder.iterdir())


def _user_files(folder: Path, most: int = 5) -> str:
    """A few of the names in ``folder``, for a message."""
    names = sorted(p.name for p in folder.iterdir())
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")


def check_writable(folder: str | Path, what: str = "--out") -> None:
    """Check that ``folder`` can be written (made, or replaced beside it) by making and removing
    a probe folder in its nearest existing ancestor, and inside it when it exists.

    Raises:
        OutputFolderError: an ancestor is a file, or the place is read-only (permissions, an
            immutable folder, a read-only file system).
    """
    folder = Path(folder).absolute()
    places = [folder] if folder.is_dir() else []
    parent = folder.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputFolderError(f"{what} {folder}: {parent} is a file, not a folder; give another {what}")
    places.append(parent)
    for place in places:
        probe = place / f".ssmm-pin-probe-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            probe.mkdir()
            probe.rmdir()
        except OSError as exc:
            raise OutputFolderError(
                f"{what} {folder}: cannot write in {place} ({exc.strerror or exc}); nothing was run: "
                f"give a writable {what}"
            ) from None


def output_folder(
    folder: str | Path,
    kind: str,
    *,
    overwrite: bool = False,
    resume: Callable[[Path], bool] | None = None,
    what: str = "--out",
) -> Path:
    """The folder a command writes its output of ``kind`` to when asked for ``folder``; checked
    before any work, so that nothing a user had is lost:

    - a new folder, or an empty one: ``folder``;
    - ssmm-pin's own output folder (:func:`is_output_folder`): ``folder`` with ``overwrite`` (the
      command replaces it) or when ``resume(folder)`` is true (the command continues it, e.g. a
      sweep of the same spec); else the next free ``folder.1``, ``folder.2``... (said on stderr);
    - a file, or a folder holding anything else: refused.

    Raises:
        OutputFolderError: ``folder`` is a file, a folder of other files, or not writable.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputFolderError(f"{what} {folder}: is a file, not a folder; nothing was run: give a folder's path")
    if folder.is_dir() and not _is_empty_folder(folder) and not is_output_folder(folder):
        raise OutputFolderError(
            f"{what} {folder}: the folder holds files that are not ssmm-pin's output ({_user_files(folder)}); "
            f"nothing was run and nothing there was touched: give a new or empty folder"
        )
    chosen = folder
    if is_output_folder(folder) and not overwrite and not (resume is not None and resume(folder)):
        n = 1
        while (chosen := folder.with_name(f"{folder.name}.{n}")).exists() and not _is_empty_folder(chosen):
            n += 1
        print(
            f"ssmm-pin: {folder} holds an earlier {output_kind(folder) or 'output'}: writing to {chosen} "
            f"(--overwrite replaces it)",
            file=sys.stderr,
        )
    check_writable(chosen, what)
    return chosen


def output_file(
    path: str | Path,
    ours: Callable[[Path], bool],
    *,
    overwrite: bool = False,
    companions: tuple[str, ...] = (),
    what: str = "--out",
) -> Path:
    """The file a command writes when asked for ``path`` (with files of the same name and the
    suffixes ``companions`` beside it, e.g. its figure), checked before any work:

    - a new path: ``path``;
    - a file ssmm-pin wrote (``ours(path)``): ``path`` with ``overwrite``, else the next free
      ``<stem>.1<suffix>``, ``<stem>.2<suffix>``... (said on stderr);
    - a folder, a user's file, or a user's companion file beside a new ``path``: refused.

    Raises:
        OutputFolderError: ``path`` is a folder or a user's file, or cannot be written.
    """
    path = Path(path)

    def taken(p: Path) -> list[Path]:
        return [q for q in (p, *(p.with_suffix(c) for c in companions)) if q.exists() or q.is_symlink()]

    if path.is_dir():
        raise OutputFolderError(f"{what} {path}: is a folder, not a file; nothing was run: give a file's path")
    if path.exists() and not ours(path):
        raise OutputFolderError(
            f"{what} {path}: the file exists and is not one ssmm-pin wrote; nothing was run and it was not "
            "touched: give a new path"
        )
    if not path.exists() and taken(path):
        raise OutputFolderError(
            f"{what} {path}: {taken(path)[0]} exists and would be overwritten; nothing was run: give a new path"
        )
    chosen = path
    if path.exists() and not overwrite:
        n = 1
        while taken(chosen := path.with_name(f"{path.stem}.{n}{path.suffix}")):
            n += 1
        print(f"ssmm-pin: {path} exists: writing to {chosen} (--overwrite replaces it)", file=sys.stderr)
    check_writable(chosen, what)
    return chosen


def remove_output(folder: str | Path) -> None:
    """Remove ``folder`` if it is ssmm-pin's output folder (``--overwrite``); anything else stays."""
    folder = Path(folder)
    if is_output_folder(folder):
        shutil.rmtree(folder)


def refuse_foreign(folder: str | Path, cache: bool = False) -> None:
    """Refuse to replace or write into ``folder`` unless it is absent, empty, ssmm-pin's output
    or (``cache``) an entry of ssmm-pin's cache.

    Raises:
        OutputFolderError: ``folder`` is a file, or a folder of files that are not ssmm-pin's.
    """
    folder = Path(folder)
    if not (folder.exists() or folder.is_symlink()):
        return
    if not folder.is_dir():
        raise OutputFolderError(f"{folder}: is a file, not a folder: it is left as it is and nothing was written")
    if not (cache or _is_empty_folder(folder) or is_output_folder(folder)):
        raise OutputFolderError(
            f"{folder}: the folder holds files that are not ssmm-pin's output ({_user_files(folder)}): "
            "it is left as it is and nothing was written"
        )


def _temporary_folder(folder: Path) -> Path:
    """A new hidden folder beside ``folder`` named with this process's pid (made with the
    umask's mode, as ``mkdir`` makes folders)."""
    while True:
        tmp = folder.with_name(f".{folder.name}-{os.getpid()}-{secrets.token_hex(4)}")
        try:
            tmp.mkdir()
            return tmp
        except FileExistsError:
            continue


@contextmanager
def atomic_folder(folder: str | Path, *, cache: bool = False) -> Iterator[Path]:
    """A temporary folder beside ``folder`` to write into; on success it replaces ``folder``
    (rename), on an error it is removed and ``folder`` is left as it was.

    Only a folder that is absent, empty or ssmm-pin's output (:func:`is_output_folder`; with
    ``cache``, any entry of ssmm-pin's cache) is replaced: a file, or a folder of a user's files,
    is refused before anything is written. A process killed at any instant leaves ``folder``
    complete (old or new) or absent, never half written: an old ``folder`` is first renamed away,
    then the new one renamed into place, and only then is the old one removed. What a killed
    process left (hidden ``.<name>-<pid>-*`` folders) is removed by the next write of ``folder``.

    Raises:
        OutputFolderError: ``folder`` is a file or a folder of other files.
    """
    folder = Path(folder)
    refuse_foreign(folder, cache)
    folder.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(folder)
    tmp = _temporary_folder(folder)
    trash = tmp.with_name(tmp.name + "-old")
    try:
        yield tmp
        refuse_foreign(folder, cache)  # still so (a user may have put files there meanwhile)
        if folder.exists():
            folder.rename(trash)
        tmp.rename(folder)
    finally:
        for leftover in (tmp, trash):
            if leftover.exists():
                shutil.rmtree(leftover, ignore_errors=True)


#: Tracked folders that the measurements themselves write (results files, the manual's figures):
#: a change there does not make a checkout ``+dirty`` in :func:`provenance`, so the second of two
#: measurements in a row records the commit its code is.
MEASURED_OUTPUTS = ("docs/results", "docs/_static")


def provenance(argv: list[str] | None = None, root: Path | None = None) -> dict:
    """What a results file says about how it was made: ``command`` (the script and its arguments,
    as run), ``date`` (UTC, ISO 8601), ``machine`` (host, CPU model and count, load average when
    the measurement starts) and ``commit`` (the short hash of the checkout at ``root``, by default
    this package's, with ``+dirty`` when a tracked file outside :data:`MEASURED_OUTPUTS` differs)."""
    import datetime
    import platform
    import shlex
    import subprocess

    args = sys.argv if argv is None else argv
    script = Path(args[0])
    try:
        script = script.resolve().relative_to(Path.cwd())
    except ValueError:
        pass
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)

    def git(*cmd: str) -> str:
        try:
            done = subprocess.run(["git", "-C", str(root), *cmd], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return ""
        return done.stdout.strip() if done.returncode == 0 else ""

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    if git("status", "--porcelain", "--untracked-files=no", "--", ".", *(f":(exclude){p}" for p in MEASURED_OUTPUTS)):
        commit += "+dirty"
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "command": shlex.join(["python", str(script), *args[1:]]),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {
            "host": platform.node(),
            "cpu": cpu,
            "cpus": os.cpu_count(),
            "load": [round(x, 2) for x in load],
            "python": platform.python_version(),
        },
        "commit": commit,
    }


def write_results(path: str | Path, data: dict, started: dict | None = None) -> Path:
    """Write a results file: ``data`` after the :func:`provenance` taken when the measurement
    started (``started``; now if None) and its ``finished`` date, as JSON, atomically (the tables
    of the README and the manual are generated from these, ``scripts/gen_tables.py``)."""
    import datetime
    import json

    finished = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    record = {**(started or provenance()), "finished": finished, **data}
    return write_text_atomic(path, json.dumps(record, indent=2, default=_jsonable) + "\n")


def _jsonable(value: object) -> object:
    """numpy scalars and arrays, tuples of dataclasses' fields, paths: as JSON values."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
