"""The meshcat 3D view, checked in a real browser (Debian's chromium driven by Playwright).

A missing browser fails these tests; they never skip.
"""

import re
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from ssmm_pin.control import PidController
from ssmm_pin.experiments import load_scenario, run
from ssmm_pin.viz.meshcat_view import MeshcatServer, RobotViewer, write_html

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
    assert {"reference", "base_trail", "ee_trace", "arm_target"} <= top, top
    n_ref = page.evaluate(
        "window.viewer.scene_tree.find(['meshcat', 'reference']).object.children[0].geometry.attributes.position.count"
    )
    assert n_ref > 100  # the reference line holds the path
    where = f"""() => {{ const o = window.viewer.scene_tree.find({VISUALS[:-1]}, 'base_link_0']).object;
        const v = new o.position.constructor(); o.getWorldPosition(v); return [v.x, v.y, v.z]; }}"""
    a = np.array(page.evaluate(where))
    page.wait_for_timeout(1500)
    b = np.array(page.evaluate(where))
    assert np.linalg.norm(b - a) > 0.05, "the base does not move while the animation plays"
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000


def test_self_contained_html_in_browser(robot, run_dir, browser, tmp_path):
    from ssmm_pin.experiments import Result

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


def test_live_view_in_browser_and_server_stopped(robot, run_dir, browser, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "ssmm_pin.cli", "view", str(run_dir), "--exit-after", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            m = re.search(r"at (http://\S+)", line)
            url = m.group(1) if m else None
        assert url, "ssmm-pin view printed no URL"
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
    code = "import sys, ssmm_pin.viz.meshcat_view; print('meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_scene_holds_the_urdf_links(robot):
    with MeshcatServer() as server:
        viewer = RobotViewer(robot, server.zmq_url)
        assert set(viewer.link_nodes) == expected_links(robot)
