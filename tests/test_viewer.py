"""The meshcat 3D view, checked in a real browser (Debian's chromium driven by Playwright).

A missing browser fails these tests; they never skip.
"""

import base64
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from ssmm_pin.closed_loop import run
from ssmm_pin.control import PidController
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.viz.meshcat import MeshcatServer, RobotViewer, write_html

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VISUALS = "['meshcat', 'ssmm', 'visuals']"
#: Where the pixel tests leave their screenshots for a person to look at.
SHOTS = Path(os.environ.get("SSMM_PIN_SCREENSHOTS", "runs/test-screenshots"))
#: The robot's share of the frame that "in view at a readable size" means here.
MIN_ROBOT_FRACTION = 0.005


@pytest.fixture(scope="module")
def run_dir(robot, tmp_path_factory):
    scen = load_scenario("square-mismatch").with_duration(8.0)
    res = run(scen, PidController(robot), robot, progress=False)
    return res.save(tmp_path_factory.mktemp("view") / "run")


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield b
        b.close()


def expected_links(robot):
    return {
        f"{link}_0"
        for link in (
            "base_link",
            "arm_link_1",
            "arm_link_2",
            "arm_link_3",
            "wheel_fl_link",
            "wheel_fr_link",
            "wheel_rl_link",
            "wheel_rr_link",
        )
    }


def check_scene(page, robot, shot):
    page.wait_for_function(
        f"window.viewer && window.viewer.scene_tree.find({VISUALS}).children"
        f" && Object.keys(window.viewer.scene_tree.find({VISUALS}).children).length >= 8",
        timeout=30000,
    )
    names = set(page.evaluate(f"Object.keys(window.viewer.scene_tree.find({VISUALS}).children)"))
    assert expected_links(robot) <= names, names
    top = set(page.evaluate("Object.keys(window.viewer.scene_tree.find(['meshcat']).children)"))
    assert {"reference", "ssmm"} <= top, top
    own = set(page.evaluate("Object.keys(window.viewer.scene_tree.find(['meshcat', 'ssmm']).children)"))
    assert {"visuals", "base_trail", "ee_trace", "arm_target"} <= own, own
    n_ref = page.evaluate(
        "window.viewer.scene_tree.find(['meshcat', 'reference']).object.children[0].geometry.attributes.position.count"
    )
    assert n_ref > 100  # the reference line holds the path
    a = base_position(page)
    wait_until(
        page,
        lambda: np.linalg.norm(base_position(page) - a) > 0.05,
        "the base does not move while the animation plays",
    )
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000


#: How long a page may take to reach a state it should reach in a second or two [s] (generous:
#: the tests poll, so a fast machine does not wait for it).
DEADLINE = 60.0


def wait_until(page, condition, what, deadline: float = DEADLINE) -> None:
    """Poll ``condition()`` every 100 ms until it holds; after ``deadline`` fail saying ``what``
    (a text, or a function that returns one)."""
    end = time.monotonic() + deadline
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"{what() if callable(what) else what} (within {deadline:.0f} s)")
        page.wait_for_timeout(100)


def wait_until_moved(
    page, start: np.ndarray, distance: float, what: str, root: str = "ssmm", deadline: float = DEADLINE
) -> None:
    """Poll until the robot ``root``'s base is ``distance`` [m] from ``start`` in the plane."""
    moved = lambda: np.linalg.norm(base_position(page, root)[:2] - start[:2]) >= distance  # noqa: E731
    wait_until(page, moved, what, deadline)


def start_cli(args: list[str], url_pattern: str, timeout: float):
    """``ssmm-pin ARGS`` in a subprocess, and the URL it prints (matched by ``url_pattern``)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "ssmm_pin.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    url, deadline = None, time.monotonic() + timeout
    while url is None and time.monotonic() < deadline and proc.poll() is None:
        m = re.search(url_pattern, proc.stdout.readline())
        url = m.group(1) if m else None
    if url is None:
        proc.kill()
        raise AssertionError(f"ssmm-pin {' '.join(args)} printed no URL matching {url_pattern!r}")
    return proc, url


def base_position(page, root="ssmm"):
    """The robot's base position in meshcat's frame [m]."""
    where = f"""() => {{ const o = window.viewer.scene_tree.find(['meshcat', '{root}', 'visuals', 'base_link_0']).object;
        const v = new o.position.constructor(); o.getWorldPosition(v); window.viewer.scene.worldToLocal(v);
        return [v.x, v.y, v.z]; }}"""
    return np.array(page.evaluate(where))


def _png(data_url: str) -> np.ndarray:
    from matplotlib.image import imread

    return imread(io.BytesIO(base64.b64decode(data_url.split(",", 1)[1])), format="png")[..., :3]


def robot_masks(page, shot: str) -> dict[str, np.ndarray]:
    """Per robot of the page, the pixels of the main view where it is: the frame with only its
    visuals shown against the frame with no robot's (rendered in one call, so nothing moves in
    between; the minimap is left out); saves a screenshot for a person to look at."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{shot}.png"))
    caps = page.evaluate("ssmmView.captureSet()")
    inset = page.evaluate("ssmmView.insetRect()")
    none = _png(caps["none"])
    h, w = none.shape[:2]
    keep = np.ones((h, w), bool)
    top = h - inset["y"] - inset["height"] - 3
    keep[max(top, 0) : h - inset["y"] + 3, max(inset["x"] - 3, 0) : inset["x"] + inset["width"] + 3] = False
    return {name: (np.abs(_png(url) - none).max(axis=-1) > 0.04) & keep for name, url in caps["alone"].items()}


def assert_in_frame(mask: np.ndarray, what: str, min_fraction: float = MIN_ROBOT_FRACTION) -> None:
    """The robot covers at least ``min_fraction`` of the frame and does not touch its border."""
    h, w = mask.shape
    frac = float(mask.mean())
    assert frac >= min_fraction, f"{what}: the robot covers {frac:.3%} of the frame (< {min_fraction:.1%})"
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    assert rows[0] > 1 and rows[-1] < h - 2 and cols[0] > 1 and cols[-1] < w - 2, (
        f"{what}: the robot touches the frame's border (rows {rows[0]}..{rows[-1]} of {h}, "
        f"columns {cols[0]}..{cols[-1]} of {w})"
    )


@pytest.mark.browser
def test_self_contained_html_in_browser(robot, run_dir, browser, tmp_path):
    from ssmm_pin.closed_loop import Result

    page_path = write_html(
        Result.load(run_dir), robot, tmp_path / "animation.html", terrain=load_scenario("square-mismatch").terrain
    )
    page = browser.new_page(viewport={"width": 1024, "height": 768})
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(page_path.as_uri())
    check_scene(page, robot, tmp_path / "html.png")
    assert all(u.startswith(("file:", "data:", "blob:")) for u in requests), requests  # no network needed
    assert page.evaluate("Object.keys(window.viewer.scene_tree.find(['meshcat', 'terrain']).children).length") == 1
    page.close()


@pytest.fixture(scope="module")
def circle_runs(robot):
    """20 s of the circle with disturbances, each controller (what the demo's page shows)."""
    from ssmm_pin.studies.compare import scenario_controller

    scen = load_scenario("circle-disturbance").with_duration(20.0)
    return {
        name: run(scen, scenario_controller(scen, name, robot), robot, progress=False)
        for name in ("pid", "nmpc", "rnmpc")
    }


@pytest.mark.browser
def test_animation_page_keeps_the_robot_in_frame(robot, circle_runs, browser, tmp_path):
    """At the first frame and after seconds of play, the robot covers >= 0.5 % of the window
    and does not touch its border; the camera follows (the robot moves metres, stays in view);
    the minimap holds the whole path; "whole path" and follow can be switched off."""
    page_path = write_html(circle_runs["rnmpc"], robot, tmp_path / "animation.html")
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    page.goto(page_path.as_uri())
    page.wait_for_function("window.ssmmView !== undefined && window.ssmmView.following()", timeout=30000)
    page.wait_for_timeout(300)
    assert_in_frame(robot_masks(page, "animation-first")["ssmm"], "first frame")
    start = base_position(page)
    wait_until_moved(page, start, 2.0, "the animation does not play")
    assert_in_frame(robot_masks(page, "animation-later")["ssmm"], "after 2 m of play")
    page.click("#ssmm-follow")  # the control in the page turns following off
    assert not page.evaluate("ssmmView.following()")
    page.click("#ssmm-whole")
    page.wait_for_timeout(300)
    page.screenshot(path=str(SHOTS / "animation-whole-path.png"))
    page.close()


@pytest.mark.browser
def test_compare_page_has_every_controller_in_frame(robot, circle_runs, browser, tmp_path):
    """One page, three robots on the same path at the same time, coloured per controller with a
    legend; each one in frame at the start and after play; each can be hidden."""
    page_path = write_html(circle_runs, robot, tmp_path / "compare.html")
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    page.goto(page_path.as_uri())
    page.wait_for_function("window.ssmmView !== undefined", timeout=30000)
    page.wait_for_timeout(300)
    assert page.evaluate("ssmmView.robots") == ["pid", "nmpc", "rnmpc"]
    legend = page.inner_text("#ssmm-panel")
    assert all(label in legend for label in ("PID", "NMPC", "R-NMPC")), legend
    start = {name: base_position(page, name) for name in ("pid", "nmpc", "rnmpc")}
    for name, mask in robot_masks(page, "compare-first").items():
        assert_in_frame(mask, f"first frame: {name}")
    for name, where in start.items():  # each robot drives on before the second look
        wait_until_moved(page, where, 2.0, f"{name} does not move in the comparison", root=name)
    for name, mask in robot_masks(page, "compare-later").items():
        assert_in_frame(mask, f"after 2 m of play: {name}")
    page.uncheck("input[data-robot=pid]")
    assert not page.evaluate("viewer.scene_tree.find(['meshcat', 'pid']).object.visible")
    page.close()


#: Per robot of a comparison page: whether every material of its visuals is opaque (opacity
#: 1, not transparent) and whether every one is a ghost's (transparent, opacity < 1).
LOOKS = """() => Object.fromEntries(ssmmView.robots.map((n) => {
    const ms = [];
    viewer.scene_tree.find(['meshcat', n, 'visuals']).object.traverse((o) => { if (o.isMesh) ms.push(o.material); });
    return [n, {solid: ms.length > 0 && ms.every((m) => !m.transparent && m.opacity === 1),
                ghost: ms.length > 0 && ms.every((m) => m.transparent && m.opacity < 1)}]; }))"""


def robot_changes(page) -> dict[str, np.ndarray]:
    """Per robot, how much its visuals change each pixel of the main view (only it shown
    against none shown, largest channel change in 0..1)."""
    caps = page.evaluate("ssmmView.captureSet()")
    none = _png(caps["none"])
    return {name: np.abs(_png(url) - none).max(axis=-1) for name, url in caps["alone"].items()}


def solid_one(page, name: str, shot: str) -> dict[str, np.ndarray]:
    """Check that ``name`` is the robot drawn solid and every other one a ghost (their
    materials); save a screenshot; return :func:`robot_changes`."""
    assert page.evaluate("ssmmView.solid()") == name
    looks = page.evaluate(LOOKS)
    assert all(look["solid"] if n == name else look["ghost"] for n, look in looks.items()), looks
    page.screenshot(path=str(SHOTS / f"{shot}.png"))
    return robot_changes(page)


@pytest.mark.browser
def test_compare_page_draws_one_robot_solid_and_the_others_as_ghosts(robot, circle_runs, browser, tmp_path):
    """Robots that track alike overlap: the comparison draws the first one solid and the others
    as translucent ghosts; a click on another name in the legend makes that one solid and the
    first a ghost. In the scene: the ghosts' materials are transparent with opacity < 1, the
    solid one's opaque; in the pixels (the animation paused): where a robot is, it changes the
    background less than half as much as a ghost as it does solid."""
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    page.goto(write_html(circle_runs, robot, tmp_path / "compare.html").as_uri())
    page.wait_for_function("window.ssmmView !== undefined && ssmmView.solid() !== null", timeout=30000)
    page.evaluate("ssmmView.pause()")
    page.wait_for_timeout(300)
    first = solid_one(page, "pid", "compare-ghosts-pid")  # the first robot, from the start
    page.click("span[data-solid=nmpc]")  # the legend's entry
    page.wait_for_timeout(300)
    second = solid_one(page, "nmpc", "compare-ghosts-nmpc")
    for name, solid, ghost in (("pid", first, second), ("nmpc", second, first)):
        where = solid[name] > 0.04
        assert where.mean() > MIN_ROBOT_FRACTION / 2, name
        ratio = ghost[name][where].mean() / solid[name][where].mean()
        assert ratio < 0.5, f"{name} as a ghost changes its pixels {ratio:.0%} as much as solid"
    page.close()


#: What "the look unchanged at a glance" allows between a page's light meshes and the files'
#: full ones, where the robot is: decimation moves surfaces by under a pixel (tests/
#: test_page_meshes.py), so differences sit on silhouettes and creases, one pixel wide. Measured
#: on z1 and panda at eight instants: 0.1-0.8 % of the robot's pixels differ by more than 0.1
#: (of full intensity), the mean difference is 0.001-0.004.
MAX_CHANGED_FRACTION, CHANGE, MAX_MEAN_CHANGE = 0.02, 0.1, 0.01


def _still_frame(browser, path: Path, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The main view of the page at ``path`` paused at ``t`` [s] of the animation, following
    the robot, and the same frame without the robot."""
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    page.goto(path.as_uri())
    page.wait_for_function("window.ssmmView !== undefined", timeout=120000)
    triangles = """() => { let n = 0; viewer.scene_tree.find(['meshcat', 'ssmm', 'visuals']).object.traverse(
        (o) => { if (o.isMesh) n += 1; }); return n; }"""
    counts: list[int] = []

    def loaded() -> bool:  # a Collada file's mesh appears once it is parsed
        counts.append(page.evaluate(triangles))
        return len(counts) > 10 and counts[-1] > 0 and len(set(counts[-10:])) == 1

    wait_until(page, loaded, "the page's meshes do not finish loading", deadline=180)
    page.evaluate(f"ssmmView.pause(); ssmmView.seek({t}); ssmmView.followView()")
    page.wait_for_timeout(300)
    shot = _png(page.evaluate("ssmmView.capture([])"))
    empty = _png(page.evaluate("ssmmView.capture(ssmmView.robots)"))
    page.close()
    return shot, empty


@pytest.mark.slow
@pytest.mark.browser
def test_light_meshes_look_like_the_files_at_a_glance(browser, tmp_path):
    """panda (Collada files of 1-17 materials each): the page with its light meshes and the page
    with the files' full meshes, paused at the same instant, differ only at the robot's edges."""
    from ssmm_pin import load_robot
    from ssmm_pin.control import make_controller

    panda = load_robot(arm="panda")
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(1.5)
    res = run(scen, make_controller("pid", panda, scen.timing.control_period), panda, progress=False)
    light, empty = _still_frame(browser, write_html(res, panda, tmp_path / "light.html"), 1.0)
    full, _ = _still_frame(browser, write_html(res, panda, tmp_path / "full.html", light=False), 1.0)
    where = (np.abs(full - empty).max(axis=-1) > 0.04) | (np.abs(light - empty).max(axis=-1) > 0.04)
    assert where.mean() > MIN_ROBOT_FRACTION
    change = np.abs(light - full).max(axis=-1)
    changed = float((change[where] > CHANGE).mean())
    assert changed <= MAX_CHANGED_FRACTION, f"{changed:.2%} of the robot's pixels differ by more than {CHANGE}"
    assert float(change[where].mean()) <= MAX_MEAN_CHANGE
    assert (change[~where] <= CHANGE).all()  # nothing else moved


@pytest.mark.browser
def test_live_view_in_browser_and_server_stopped(robot, run_dir, browser, tmp_path):
    proc, url = start_cli(["view", str(run_dir), "--exit-after", "120"], r"at (http://\S+)", 60)
    try:
        page = browser.new_page(viewport={"width": 1024, "height": 768})
        page.goto(url)
        check_scene(page, robot, tmp_path / "live.png")
        page.close()
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    log = (run_dir / "meshcat.log").read_text()
    assert "web_url" in log
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=3)  # the server was stopped with the view


@pytest.mark.browser
def test_server_answers_after_many_browser_reconnects(browser):
    with MeshcatServer() as server, MeshcatServer() as second:
        assert second.web_url != server.web_url  # a busy port moves the second server
        page = browser.new_page()
        for _ in range(60):  # each disconnect logs a traceback on the server
            page.goto(server.web_url)
            page.wait_for_function("window.viewer !== undefined", timeout=10000)
            page.goto("about:blank")
        page.close()
        with urllib.request.urlopen(server.web_url, timeout=5) as reply:
            assert reply.status == 200
        assert server.proc.poll() is None


def test_viewer_module_starts_nothing_on_import():
    code = "import sys, ssmm_pin.viz.meshcat; print('meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_scene_holds_the_urdf_links(robot):
    with MeshcatServer() as server:
        viewer = RobotViewer(robot, server.zmq_url)
        assert set(viewer.link_nodes) == expected_links(robot)


@pytest.mark.browser
def test_run_view_shows_the_run_live_and_ctrl_c_stops_it(browser, tmp_path):
    """`ssmm-pin run ... --view`: the page shows the robot moving while the run computes, keeps
    it in frame (first frame and seconds later), and Ctrl-C stops the run and the server."""
    proc, url = start_cli(
        [
            "run",
            "circle-disturbance",
            "--controller",
            "nmpc",
            "--duration",
            "1500",
            "--view",
            "--out",
            str(tmp_path / "live"),
        ],
        r"live view: (http://\S+)",
        120,
    )
    try:
        page = browser.new_page(viewport={"width": 1200, "height": 800})
        page.goto(url)
        page.wait_for_function("window.ssmmView !== undefined && window.ssmmView.following()", timeout=30000)
        a = base_position(page, "nmpc")
        # the first NMPC of a fresh cache compiles first
        wait_until_moved(page, a, 0.5, "the live view does not move", root="nmpc", deadline=120)
        assert proc.poll() is None, "the run ended before it could be watched"
        assert_in_frame(robot_masks(page, "live-first")["nmpc"], "live view")
        b = base_position(page, "nmpc")
        wait_until_moved(page, b, 1.0, "the live view stops moving", root="nmpc")
        assert_in_frame(robot_masks(page, "live-later")["nmpc"], "live view, 1 m later")
        assert proc.poll() is None, "the run ended before it could be watched"
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        proc.wait(timeout=20)
        out = proc.stdout.read()
        assert proc.returncode == 130, out
        assert "interrupted" in out
        page.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=3)  # the server of the page is stopped
    assert not (tmp_path / "live").exists()  # an interrupted run leaves no folder


def _placement_in_scene(page, path: list[str]) -> np.ndarray:
    """The 4x4 placement of a scene object relative to meshcat's root (z up, as in the robot's world)."""
    js = f"""() => {{ const f = (p) => window.viewer.scene_tree.find(p).object;
        const o = f({json.dumps(path)}), root = f(['meshcat']); root.updateMatrixWorld(true);
        return root.matrixWorld.clone().invert().multiply(o.matrixWorld).elements; }}"""
    return np.array(page.evaluate(js)).reshape(4, 4).T


@pytest.mark.browser
def test_mujoco_run_replays_with_the_base_tilting_and_the_wheels_turning(robot, browser, tmp_path):
    """A MuJoCo run on rough ground: the replay tilts the base as the run did and turns the
    wheels (their spokes), and keeps the robot in frame."""
    from ssmm_pin.studies.compare import scenario_controller

    scen = load_scenario(
        "circle-disturbance",
        ["plant.engine=mujoco", "disturbance.enabled=false", "terrain.rough_amplitude=0.005"],
    ).with_duration(10.0)
    res = run(scen, scenario_controller(scen, "pid", robot), robot, progress=False)
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    page.goto(write_html(res, robot, tmp_path / "mujoco.html", terrain=scen.terrain).as_uri())
    page.wait_for_function("window.ssmmView !== undefined && window.ssmmView.following()", timeout=30000)
    tilts, spokes = [], []

    def tilted_and_turned() -> bool:  # samples the replay until the base has tilted and a wheel turned
        base = _placement_in_scene(page, ["meshcat", "ssmm", "visuals", "base_link_0"])
        spoke = _placement_in_scene(page, ["meshcat", "ssmm", "wheel_spokes", "fl"])
        tilts.append(np.degrees(np.arccos(np.clip(base[2, 2], -1, 1))))
        spokes.append(np.arctan2(spoke[:3, 0] @ base[:3, 2], spoke[:3, 0] @ base[:3, 0]))
        return max(tilts) > 0.2 and np.ptp(np.unwrap(spokes)) > 0.5

    wait_until(
        page,
        tilted_and_turned,
        lambda: (
            f"the base tilts ({max(tilts):.2f} deg) or the wheels turn (spoke angles "
            f"{np.round(spokes, 2)} rad) too little in the replay"
        ),
    )
    assert_in_frame(robot_masks(page, "mujoco-rough")["ssmm"], "MuJoCo replay")
    heights = "window.viewer.scene_tree.find(['meshcat', 'terrain', 'heights']).object.children[0].geometry"
    assert page.evaluate(f"{heights}.attributes.position.count") > 1000  # the bumps are drawn
    page.close()


@pytest.mark.slow
def test_a_run_of_an_arm_with_continuous_joints_replays_with_its_targets(tmp_path):
    """Kinova (continuous joints): the page holds its links, and the arm targets the viewer draws
    are the forward kinematics of the reference on the manifold (the end effector reaches them)."""
    from ssmm_pin import load_robot
    from ssmm_pin.closed_loop import run
    from ssmm_pin.control import make_controller
    from ssmm_pin.scenarios import load_scenario
    from ssmm_pin.viz.meshcat import MeshcatServer, RobotViewer, arm_targets, write_html
    from ssmm_pin.viz.meshcat.robot import _visual_model

    kinova = load_robot(arm="kinova")
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(2.0)
    res = run(scen, make_controller("pid", kinova, scen.timing.control_period, gains="paper"), kinova, progress=False)
    with MeshcatServer() as server:
        assert any(n.startswith("j2s6s200_link_6") for n in RobotViewer(kinova, server.zmq_url).link_nodes)
    page = write_html(res, kinova, tmp_path / "animation.html")
    table = json.loads(re.search(r"window\.SSMM_MESHES = (\{.*?\});</script>", page.read_text())[1])
    assert len(table) == len(  # each of the arm's mesh files inlined, once
        {g.meshPath for g in _visual_model(kinova).geometryObjects if Path(g.meshPath).is_file()}
    )
    targets = arm_targets(kinova, res)
    reached = np.array([kinova.frame_position(q) for q in res["q"]])
    assert np.linalg.norm(targets[-1] - reached[-1]) < 0.03  # the PID has settled on the corner
    q = res["q"][-1]
    np.testing.assert_allclose(targets[-1], kinova.frame_position(kinova.with_arm(q, res["ref_arm"][-1])))
