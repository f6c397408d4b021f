"""What the tests of commands run in other processes share: a command's descendants (from /proc),
whether they live, a stop by a signal polled against a deadline, programs that never finish
(a compiler, a generator), and the check that a cold cache was built once."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

#: What the package promises on SIGINT or SIGTERM: the process and every descendant gone within [s].
STOP_WITHIN = 2.0
#: How long a command may take to reach the stage a test stops it in [s] (generous: a loaded machine).
REACH_WITHIN = 240.0


def parent(pid: int) -> int | None:
    """The parent process of ``pid`` (from /proc; None when it is gone)."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


def descends_from(pid: int | None, ancestor: int) -> bool:
    """Whether process ``pid`` is a descendant of ``ancestor``."""
    while pid not in (None, 0, 1):
        pid = parent(pid)  # type: ignore[arg-type]
        if pid == ancestor:
            return True
    return False


def children(pid: int) -> list[int]:
    """Every descendant process of ``pid`` (one pass over /proc)."""
    parents = {int(d.name): parent(int(d.name)) for d in Path("/proc").glob("[0-9]*")}
    kids, frontier = [], [pid]
    while frontier:
        here = frontier.pop()
        found = [child for child, p in parents.items() if p == here]
        kids += found
        frontier += found
    return kids


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def start(args: list[str], log: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    """``args`` in a session of its own (its pid is its process group), output to the file ``log``
    (a file, not a pipe: the command can never block on writing its output)."""
    with log.open("w") as fh:
        return subprocess.Popen(args, stdout=fh, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def cli(*argv: str, prelude: str = "") -> list[str]:
    """The command line of ``ssmm-pin argv``: ``python -m ssmm_pin``, or with a ``prelude``
    (code run first in the same process, e.g. a slow stage) ``python -c``."""
    if not prelude:
        return [sys.executable, "-m", "ssmm_pin", *argv]
    program = "import sys\nfrom ssmm_pin.cli import main\nsys.argv[1:] = {!r}\nsys.exit(main())"  # as the program
    return [sys.executable, "-c", prelude + "\n" + program.format(list(argv))]


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    """``ssmm-pin argv`` run to its end (at most 10 min); fails unless it exits 0."""
    proc = subprocess.run(cli(*argv), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def wait_for(proc: subprocess.Popen, reached, log: Path, what: str, within: float = REACH_WITHIN) -> None:
    """Poll until ``reached()`` holds; fail (and kill the command) when ``proc`` ends first or
    ``within`` seconds pass."""
    deadline = time.monotonic() + within
    while not reached():
        if proc.poll() is not None or time.monotonic() > deadline:
            kill(proc)
            raise AssertionError(
                f"the command did not reach {what} (exit {proc.returncode}):\n{log.read_text()[-3000:]}"
            )
        time.sleep(0.05)


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL ``proc``'s process group (a test's clean-up) and reap it."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


def stop(proc: subprocess.Popen, sig: int, also=(), group: bool | None = None) -> list:
    """Send ``sig`` to the process group (``group``; by default for SIGINT, as a terminal's Ctrl-C
    does) or to the process (by default for SIGTERM, as a supervisor or ``timeout`` does), and
    poll until the process, its descendants at that moment and the pids ``also`` are gone, or
    :data:`STOP_WITHIN` passes. Returns what still ran then ("main" and pids); the command is
    killed after."""
    watched = list(dict.fromkeys(children(proc.pid) + list(also)))
    deadline = time.monotonic() + STOP_WITHIN
    if sig == signal.SIGINT if group is None else group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    while (proc.poll() is None or any(alive(p) for p in watched)) and time.monotonic() < deadline:
        time.sleep(0.02)
    running = ["main"] * (proc.poll() is None) + [p for p in watched if alive(p)]
    for pid in running:
        if pid != "main":
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    kill(proc)
    return running


#: The working part of a slow tool (what gcc's cc1 is to the ``cc`` driver): it writes part of its
#: output at ``argv[1]``, records its pid in the file ``argv[2]``, and works on for ten minutes.
_WORKER = """import os, sys, time
open(sys.argv[1], "w").write("part of the output")
with open(sys.argv[2], "a") as fh:
    fh.write(f"{os.getpid()}\\n")
time.sleep(600)"""


def slow_tool(path: Path, pids: Path, output: str, version: str = "") -> str:
    """A program at ``path`` that records its pid in ``pids`` and starts its working part (a
    child process) on the output path the shell expression ``output`` names, then waits for it;
    ``version``: the program whose ``--version`` it answers with. Returns its path."""
    lines = ["#!/bin/sh"]
    if version:
        lines.append(f'if [ "$1" = "--version" ]; then exec {version} --version; fi')
    lines += [
        f"echo $$ >> {pids}",
        f"{sys.executable} -c '{_WORKER}' {output} {pids} &",
        "wait",
    ]
    path.write_text("\n".join(lines) + "\n")
    path.chmod(0o755)
    return str(path)


#: The file a :func:`slow_compiler` writes in its ``$TMPDIR``, as gcc's cc1 writes its assembly there.
ASSEMBLY = "ssmm-test-part.s"


def slow_compiler(folder: Path, pids: Path) -> str:
    """A C compiler (``$CC``) whose working part writes part of its assembly in ``$TMPDIR``
    (:data:`ASSEMBLY`) and never finishes."""
    return slow_tool(folder / "slowcc", pids, f'"${{TMPDIR:-/tmp}}/{ASSEMBLY}"', version="cc")


def slow_generator(folder: Path, pids: Path) -> str:
    """An ``ssmm-symgen`` (``$SSMM_PIN_SYMGEN``) that writes part of a function into its output
    folder (its last argument) and never finishes."""
    return slow_tool(folder / "slowsymgen", pids, '"$(eval echo \\${$#})/aba.casadi"')


def recorded_pids(pids: Path) -> list[int]:
    """The pids a slow tool recorded (its own, then its working part's)."""
    return [int(x) for x in pids.read_text().split()] if pids.is_file() else []


def built_once(cache: Path, arm: str) -> None:
    """The cold cache ``cache`` holds the symbolic functions of the robot with ``arm`` and nothing
    else, every entry was built once (one line each in the parts' ``build.log``), and the arm's
    composed URDF is there once, with no temporary file beside it."""
    from ssmm_pin import load_robot
    from ssmm_pin.dynamics.symbolic import _cache_key, backend_name

    for part in ("symbolic", "codegen"):
        built = [line.split()[1] for line in (cache / part / "build.log").read_text().splitlines()]
        assert built and len(built) == len(set(built)), f"{part}: built more than once: {built}"
    arms = [p.name for p in (cache / "arms").iterdir()]
    assert len(arms) == 1 and arms[0].startswith(f"ssmm_{arm}-") and arms[0].endswith(".urdf"), arms
    key = _cache_key(load_robot(arm=arm).model, backend_name())
    assert [p.name for p in (cache / "symbolic").iterdir() if p.is_dir()] == [key]
