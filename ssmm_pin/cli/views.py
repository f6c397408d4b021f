"""The 3D views of the commands: ``ssmm-pin view`` (a run folder in the browser, or as HTML), the
``--html`` pages of ``run`` and ``compare``, and their ``--view`` live scene."""

from __future__ import annotations

import argparse
import contextlib
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np


def _view_robot(args: argparse.Namespace, res, run_dir: Path):
    """The robot of ``view``: ``--arm``, ``--urdf``, else the URDF kept with the run (or recorded)."""
    from ssmm_pin import load_robot

    kept = run_dir / Path(res.metadata.get("robot_urdf", "")).name  # the composed URDF kept with the run
    if args.arm is not None:
        return load_robot(arm=args.arm)
    if args.urdf is not None:
        return load_robot(args.urdf)
    return load_robot(kept if kept.suffix == ".urdf" and kept.is_file() else res.metadata.get("robot_urdf"))


def _sleep_until(exit_after: float | None) -> None:
    """Sleep until ``exit_after`` seconds have passed (None: forever), or Ctrl-C."""
    import time

    try:
        deadline = time.monotonic() + exit_after if exit_after else None
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass


def cmd_view(args: argparse.Namespace) -> int:
    import time
    import tomllib

    from ssmm_pin.closed_loop import Result
    from ssmm_pin.files import output_file
    from ssmm_pin.scenarios.scenario import scenario_from_dict
    from ssmm_pin.viz.meshcat import MeshTable, RobotViewer, ViewServer, is_page, page_config, write_html

    # A page of ours is replaced only with --overwrite (else the next free NAME.1.html); a user's
    # file or a folder is refused, before any work.
    html = output_file(args.html, is_page, overwrite=args.overwrite, what="--html") if args.html else None
    run_dir = Path(args.run_dir)
    res = Result.load(run_dir)
    terrain = scenario_from_dict(
        tomllib.loads(res.scenario_toml), str(run_dir / "scenario.toml"), any_tables=True
    ).terrain
    robot = _view_robot(args, res, run_dir)
    if html is not None:
        start = time.perf_counter()
        path = write_html(res, robot, html, fps=args.fps, terrain=terrain)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - start:.1f} s")
        return 0
    with ViewServer(run_dir / "meshcat.log") as server:
        meshes = MeshTable()
        viewer = RobotViewer(robot, server.zmq_url, meshes=meshes)
        viewer.add_terrain(terrain, res)
        frames = viewer.animate(res, args.fps)
        server.set_page(page_config({"ssmm": viewer}, np.column_stack([res["ref_x"], res["ref_y"]])), meshes)
        print(f"playing {frames} frames of {run_dir} at {server.url}", flush=True)
        print("stop with Ctrl-C", flush=True)
        _sleep_until(args.exit_after)
    return 0


def register_view(sub) -> None:
    """``ssmm-pin view``."""
    p = sub.add_parser("view", help="play a run folder in the browser (meshcat), or write it as HTML")
    p.add_argument("run_dir", help="a run folder (from `ssmm-pin run` or `compare`)")
    p.add_argument("--html", default=None, metavar="FILE", help="write a self-contained HTML page instead of serving")
    p.add_argument(
        "--overwrite", action="store_true", help="replace a page ssmm-pin wrote at --html (never a user's file)"
    )
    p.add_argument("--fps", type=float, default=10.0, help="animation frame rate [frames/s] (subsampling)")
    p.add_argument("--urdf", default=None, help="robot URDF (default: the one recorded in the run)")
    p.add_argument(
        "--arm", default=None, metavar="NAME|PATH", help="the arm the run was made with (default: the recorded URDF)"
    )
    p.add_argument("--exit-after", type=float, default=None, metavar="S", help="stop serving after S seconds")
    p.set_defaults(func=cmd_view)


def html_for(args: argparse.Namespace, folders: list[Path], together: Path | None = None) -> None:
    """With ``--html``: an animation page per run folder, and with ``together`` one page with
    every run of ``folders`` on the same path (the comparison)."""
    if not getattr(args, "html", False):
        return
    import tomllib

    from ssmm_pin import load_robot
    from ssmm_pin.closed_loop import Result
    from ssmm_pin.scenarios.scenario import scenario_from_dict
    from ssmm_pin.viz.meshcat import write_html

    robot = load_robot(arm=getattr(args, "arm", None))
    runs = {}
    for folder in folders:
        res = runs[folder.name] = Result.load(folder)
        terrain = scenario_from_dict(tomllib.loads(res.scenario_toml), str(folder), any_tables=True).terrain
        print(f"3D view: {write_html(res, robot, folder / 'animation.html', terrain=terrain)}")
    if together is not None:
        print(f"3D view, all controllers: {write_html(runs, robot, together, terrain=terrain)}")


def serve_until_interrupted(exit_after: float | None, stop: threading.Event | None) -> None:
    """Keep a view up until Ctrl-C / SIGTERM (``stop`` set, or ``exit_after`` seconds)."""
    import time

    deadline = time.monotonic() + exit_after if exit_after else None
    try:
        while (deadline is None or time.monotonic() < deadline) and not (stop is not None and stop.is_set()):
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    if stop is not None:
        stop.clear()


@contextlib.contextmanager
def live_view(args: argparse.Namespace, scen, robot, names: list[str], log: Path) -> Iterator:
    """With ``--view``: the managed meshcat server and the page of a live scene with one robot
    per name; yields the scene (or None without ``--view``)."""
    if not getattr(args, "view", False):
        yield None
        return
    from ssmm_pin.closed_loop.runner import initial_configuration
    from ssmm_pin.viz.meshcat import LiveScene, ViewServer
    from ssmm_pin.viz.style import color_of, label_of

    ref = scen.build_reference(robot)
    t = np.arange(0.0, scen.duration, scen.timing.control_period)
    rows = ref.sample(t)
    log.parent.mkdir(parents=True, exist_ok=True)
    with ViewServer(log) as server:
        live = LiveScene(
            server,
            robot,
            np.column_stack([rows["x"], rows["y"]]),
            {n: (color_of(n), label_of(n)) for n in names},
            rate=args.view_rate,
            terrain=scen.terrain,
            q0=initial_configuration(scen, robot, ref),
        )
        print(
            f"live view: {server.url} (at most {args.view_rate:g} updates/s; Ctrl-C stops the run and the view)",
            flush=True,
        )
        yield live
        print("run finished; the view stays up: stop it with Ctrl-C", flush=True)
        serve_until_interrupted(args.exit_after, args.stop)
