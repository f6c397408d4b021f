"""Sweeps: local pool and Dask give the same table; failures are recorded; interrupted sweeps resume."""

import numpy as np

from ssmm_pin.cli import main
from ssmm_pin.experiments.sweep import TIMING_COLUMNS, SweepSpec, read_table, sweep

SPEC = SweepSpec(
    scenario="circle-disturbance",
    controllers=("pid",),
    vary={"disturbance.angular_amplitude": (0.0, 0.3, 3), "terrain.mu": (0.4, 0.8, 2)},
    duration=2.0,
)


def comparable(rows):
    return sorted(tuple((k, v) for k, v in sorted(r.items()) if k not in TIMING_COLUMNS) for r in rows)


def test_local_pool_and_dask_give_the_same_table(tmp_path):
    local = sweep(SPEC, tmp_path / "local", workers=2, progress=False)
    dask = sweep(SPEC, tmp_path / "dask", workers=2, dask_local=True, progress=False)
    assert len(local) == 6 and all(r["status"] == "ok" for r in local)
    assert comparable(local) == comparable(dask)
    assert len({r["C_zeta_b"] for r in local}) == 6  # the varied values change the runs
    assert (tmp_path / "local" / "sweep_terrain_mu.png").is_file()


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    spec = SweepSpec(
        scenario="circle-disturbance", controllers=("pid",), vary={"arm.width": (0.02, 0.5, 2)}, duration=1.0
    )
    rows = sweep(spec, tmp_path, progress=False)
    status = {r["arm.width"]: r for r in rows}
    assert status[0.02]["status"] == "ok"
    assert status[0.5]["status"] == "error" and "UnreachableTargetError" in status[0.5]["error"]
    assert np.isnan(status[0.5]["C_zeta_b"])


def test_interrupted_sweep_resumes_to_the_same_table(tmp_path):
    whole = sweep(SPEC, tmp_path / "whole", progress=False)
    part = sweep(SPEC, tmp_path / "resumed", max_runs=2, progress=False)
    assert len(part) == 2
    resumed = sweep(SPEC, tmp_path / "resumed", progress=False)
    assert comparable(resumed) == comparable(whole)
    kept = {r["run_id"]: r for r in part}
    for r in resumed:  # finished runs are not redone: their rows are unchanged, timings included
        if r["run_id"] in kept:
            assert r == kept[r["run_id"]]


def test_cli_sweep_and_random_samples(tmp_path, capsys):
    out = tmp_path / "cli"
    assert (
        main(
            [
                "sweep",
                "circle-disturbance",
                "--controller",
                "pid",
                "--vary",
                "terrain.mu=0.3:0.9:2",
                "--samples",
                "2",
                "--seed",
                "3",
                "--duration",
                "1",
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = read_table(out / "results.csv")
    assert len(rows) == 2 and all(0.3 <= r["terrain.mu"] <= 0.9 for r in rows)
    assert main(["sweep", "circle-disturbance", "--vary", "terrain.mu=0.3:0.9"]) == 2
    assert "KEY=LO:HI:N" in capsys.readouterr().err
