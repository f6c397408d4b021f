"""The generated-code cache: one build when two processes want the same entry, least recently
used entries evicted beyond the size limit, `ssmm-pin cache info|clear`."""

import subprocess
import sys
import textwrap
from pathlib import Path

import casadi as ca
import pytest

from ssmm_pin.cli import main
from ssmm_pin.dynamics import cache
from ssmm_pin.dynamics.codegen import compiled, compiled_library
from ssmm_pin.errors import SsmmError

BUILD = textwrap.dedent(
    """
    import sys, time
    import casadi as ca
    from ssmm_pin.dynamics.codegen import compiled, compiled_library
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


#: The same, building in the background (the caller runs on while a thread compiles).
BUILD_LATER = BUILD.replace(
    'g = compiled([f], "busy")["busy"]',
    'from ssmm_pin.dynamics.background import compiled_later\ng = compiled_later([f], "busy").functions()["busy"]',
)


@pytest.mark.slow
@pytest.mark.parametrize("scripts", [(BUILD, BUILD), (BUILD_LATER, BUILD_LATER), (BUILD, BUILD_LATER)])
def test_two_processes_building_the_same_entry_compile_it_once(tmp_path, monkeypatch, scripts):
    import time

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path / "cache"))
    start = time.time() + 2.0
    procs = [
        subprocess.Popen([sys.executable, "-c", script, str(start)], stdout=subprocess.PIPE, text=True)
        for script in scripts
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


# The cache heals: an entry that does not match its manifest, does not load, or was built at a
# fallback level is rebuilt with a warning naming it; a compiler killed by a signal caches nothing.

BUILD_ONE = (
    "from tests.test_cache import _fn; from ssmm_pin.dynamics.codegen import compiled; compiled([_fn('h', 2.0)], 'h')"
)


def _built_elsewhere(tmp_path, monkeypatch):
    """The library of _fn('h') built by another process (not loaded in this one)."""
    import os

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1]), os.environ.get("PYTHONPATH", "")]),
    }
    subprocess.run([sys.executable, "-c", BUILD_ONE], check=True, env=env, timeout=120)
    (lib,) = (tmp_path / "codegen").glob("h-*.so")
    return lib


def _value(lib_folder) -> float:
    return float(compiled([_fn("h", 2.0)], "h")["h"](ca.DM([0.5, 0.0, 0.0]))[0])


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_a_damaged_library_is_rebuilt_with_a_warning_naming_it(tmp_path, monkeypatch, damage):
    import math

    from ssmm_pin.errors import CacheRebuildWarning

    lib = _built_elsewhere(tmp_path, monkeypatch)
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 2] if damage == "truncated" else b"\x7fELF not a library" * 100)
    with pytest.warns(CacheRebuildWarning, match=rf"{lib.name}.*checksum"):
        assert math.isclose(_value(lib.parent), 2.0 * math.sin(0.5))
    assert cache.file_sha256(lib) == cache.read_manifest(lib)["sha256"]
    assert len((lib.parent / "build.log").read_text().splitlines()) == 2  # built, then rebuilt once


@pytest.mark.slow
def test_a_library_that_does_not_load_is_rebuilt_even_when_its_checksum_matches(tmp_path, monkeypatch):
    import math

    from ssmm_pin.errors import CacheRebuildWarning

    lib = _built_elsewhere(tmp_path, monkeypatch)
    lib.write_bytes(b"garbage" * 500)
    manifest = cache.read_manifest(lib)
    cache.write_manifest(lib, {**manifest, "sha256": cache.file_sha256(lib)})  # a consistent, broken entry
    with pytest.warns(CacheRebuildWarning, match=rf"{lib.name}: it does not load"):
        assert math.isclose(_value(lib.parent), 2.0 * math.sin(0.5))


@pytest.mark.slow
def test_an_entry_without_manifest_or_from_another_compiler_is_rebuilt(tmp_path, monkeypatch):
    from ssmm_pin.errors import CacheRebuildWarning

    lib = _built_elsewhere(tmp_path, monkeypatch)
    cache.manifest_path(lib).unlink()
    with pytest.warns(CacheRebuildWarning, match=rf"{lib.name}: it has no manifest"):
        _value(lib.parent)
    cache.write_manifest(lib, {**cache.read_manifest(lib), "compiler": "gcc (Other) 9.1.0"})
    with pytest.warns(CacheRebuildWarning, match=r"built by 'gcc \(Other\) 9.1.0'"):
        _value(lib.parent)
    assert len((lib.parent / "build.log").read_text().splitlines()) == 3


def _fake_cc(tmp_path, body: str) -> str:
    path = tmp_path / "fakecc"
    path.write_text(f'#!/bin/sh\nif [ "$1" = "--version" ]; then exec cc --version; fi\n{body}\n')
    path.chmod(0o755)
    return str(path)


def _killed_by(sig: str) -> str:
    """A compiler body that dies of ``sig``, whatever disposition it inherited: a shell started in
    the background of a non-interactive shell ignores SIGINT, and cannot restore its default."""
    return f"exec {sys.executable} -c 'import os, signal; signal.signal(signal.{sig}, signal.SIG_DFL); os.kill(os.getpid(), signal.{sig})'"


def test_a_compiler_killed_by_a_signal_is_an_interrupt_and_caches_nothing(tmp_path, monkeypatch):
    from ssmm_pin.errors import CompilerInterrupted

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", _fake_cc(tmp_path, _killed_by("SIGTERM")))
    with pytest.raises(CompilerInterrupted, match=r"killed by SIGTERM while compiling k-\w+\.so; nothing was cached"):
        compiled([_fn("k", 1.0)], "k")
    assert [p.suffix for p in (tmp_path / "codegen").glob("k-*")] == [".lock"]  # no -O1 library under the -O2 key
    monkeypatch.setenv("CC", _fake_cc(tmp_path, _killed_by("SIGINT")))
    with pytest.raises(KeyboardInterrupt, match="killed by SIGINT"):
        compiled([_fn("k", 1.0)], "k")
    assert [p.suffix for p in (tmp_path / "codegen").glob("k-*")] == [".lock"]


def test_the_partial_output_of_a_build_killed_outright_is_removed_by_the_next_build(tmp_path, monkeypatch):
    """A process killed by SIGKILL mid-compile cannot clean up: its temporary folder is removed by
    the next build of that library (which holds the entry's lock, so no other build owns it)."""
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    lib = compiled_library([_fn("k", 1.0)], "k")
    lib.unlink()
    stale = lib.parent / f".tmp-{lib.name}-x1y2z3"
    stale.mkdir()
    (stale / "k.so").write_bytes(b"part of a library")
    other = lib.parent / ".tmp-other.so-a1b2c3"  # another library's build, perhaps running
    other.mkdir()
    compiled([_fn("k", 1.0)], "k")
    assert not stale.exists() and other.is_dir() and lib.is_file()


def test_a_compiler_that_reports_success_without_a_library_is_a_named_error(tmp_path, monkeypatch):
    from ssmm_pin.errors import CompilationError

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", _fake_cc(tmp_path, "exit 0"))
    with pytest.raises(CompilationError, match=r"exited 0 but wrote no k\.so"):
        compiled([_fn("k", 1.0)], "k")
    assert [p.suffix for p in (tmp_path / "codegen").glob("k-*")] == [".lock"]


def test_a_fallback_build_is_recorded_shown_and_rebuilt_at_the_intended_level_later(tmp_path, monkeypatch, capsys):
    from ssmm_pin.dynamics import codegen
    from ssmm_pin.errors import CacheRebuildWarning

    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path))
    fails_at_o2 = (
        'case " $* " in *" -O2 "*) echo "internal compiler error: Segmentation fault" >&2; exit 4;; esac\nexec cc "$@"'
    )
    monkeypatch.setenv("CC", _fake_cc(tmp_path, fails_at_o2))
    compiled([_fn("f", 1.0)], "f")
    (lib,) = (tmp_path / "codegen").glob("f-*.so")
    manifest = cache.read_manifest(lib)
    assert (manifest["level"], manifest["intended"]) == ("-O1", "-O2") and "Segmentation fault" in manifest["failed"][0]
    assert main(["cache", "info"]) == 0
    assert f"fallback build: {lib} at -O1 (intended -O2" in capsys.readouterr().out
    monkeypatch.delenv("CC")  # the compiler works again (same compiler: `cc --version` is the same)
    compiled([_fn("f", 1.0)], "f")  # within FALLBACK_RETRY_S: used as it is
    assert cache.read_manifest(lib)["level"] == "-O1"
    monkeypatch.setattr(codegen, "FALLBACK_RETRY_S", 0.0)
    with pytest.warns(CacheRebuildWarning, match=rf"{lib.name}: it was built at the fallback level -O1; retrying -O2"):
        compiled([_fn("f", 1.0)], "f")
    assert cache.read_manifest(lib)["level"] == "-O2" and cache.info()["fallbacks"] == []
