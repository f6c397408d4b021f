"""The generated-code cache: one build when two processes want the same entry, least recently
used entries evicted beyond the size limit, `ssmm-pin cache info|clear`."""

import subprocess
import sys
import textwrap

import casadi as ca
import pytest

from ssmm_pin.cli import main
from ssmm_pin.dynamics import cache
from ssmm_pin.dynamics.codegen import compiled
from ssmm_pin.errors import SsmmError

BUILD = textwrap.dedent(
    """
    import sys, time
    import casadi as ca
    from ssmm_pin.dynamics.codegen import compiled
    x = ca.SX.sym("x", 40)
    y = x
    for k in range(60):  # enough straight-line code for the compiler to take a moment
        y = ca.sin(y) * ca.cos(y + k) + y * 1e-3
    f = ca.Function("busy", [x], [ca.sum1(y)])
    start = float(sys.argv[1])
    while time.time() < start:  # both processes ask at the same instant
        time.sleep(0.001)
    g = compiled([f], "busy")["busy"]
    print(float(g(ca.DM.ones(40))))
    """
)


def test_two_processes_building_the_same_entry_compile_it_once(tmp_path, monkeypatch):
    import time

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path / "cache"))
    start = time.time() + 2.0
    procs = [
        subprocess.Popen([sys.executable, "-c", BUILD, str(start)], stdout=subprocess.PIPE, text=True) for _ in range(2)
    ]
    outs = [p.communicate(timeout=300)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    assert outs[0] == outs[1] and outs[0]  # both loaded the same library and got the same value
    log = (tmp_path / "cache" / "codegen" / "build.log").read_text().splitlines()
    assert len(log) == 1, log  # one process compiled, the other waited for it
    libs = list((tmp_path / "cache" / "codegen").glob("busy-*.so"))
    assert len(libs) == 1 and not list((tmp_path / "cache" / "codegen").glob(".tmp-*"))


def _fn(name: str, k: float) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function(name, [x], [ca.sin(x) * k])


def test_least_recently_used_entries_go_first_beyond_the_limit(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    folder = tmp_path / "codegen"
    compiled([_fn("a", 1.0)], "a")
    size = next(folder.glob("a-*.so")).stat().st_size
    monkeypatch.setenv("SSMM_PIN_CACHE_MAX_MB", str(2.5 * size / 1e6))  # room for two libraries
    compiled([_fn("b", 2.0)], "b")
    assert {p.name.split("-")[0] for p in folder.glob("*.so")} == {"a", "b"}
    import os
    import time

    old = time.time() - 100
    os.utime(next(folder.glob("b-*.so")), (old, old))  # b used long ago
    compiled([_fn("a", 1.0)], "a")  # a used again (a cache hit: no build)
    compiled([_fn("c", 3.0)], "c")
    assert {p.name.split("-")[0] for p in folder.glob("*.so")} == {"a", "c"}  # b, the least recent, went
    assert len((folder / "build.log").read_text().splitlines()) == 3  # a, b, c built once each


def test_bad_limit_is_a_named_error(monkeypatch):
    monkeypatch.setenv("SSMM_PIN_CACHE_MAX_MB", "lots")
    with pytest.raises(SsmmError, match=r"SSMM_PIN_CACHE_MAX_MB must be a size in MB > 0, got 'lots'"):
        cache.limit_bytes()


def test_cache_command_reports_and_clears(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    compiled([_fn("d", 4.0)], "d")
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path) in out and "codegen      1 entries" in out
    assert main(["cache", "clear"]) == 0
    assert "removed 1 entries" in capsys.readouterr().out
    assert cache.entries() == []
