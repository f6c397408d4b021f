"""The pages' light meshes: decimated within a tolerance of the file's shape, cached once, and
embedded once per page however many robots show them; an arm's page stays light."""

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
import umsgpack

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control import make_controller
from ssmm_pin.errors import CacheRebuildWarning
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.viz.meshcat import PAGE_FACES, page_mesh, write_html
from ssmm_pin.viz.meshcat.meshes import _file_parts


def _visual_files(robot) -> list[str]:
    from ssmm_pin.viz.meshcat.robot import _visual_model

    return sorted({g.meshPath for g in _visual_model(robot).geometryObjects if g.meshPath.lower().endswith(".dae")})


@pytest.fixture(scope="module")
def z1():
    return load_robot(arm="z1")


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.mark.slow
def test_decimation_keeps_the_shape_within_tolerance_and_is_cached_once(z1, cache):
    """Each z1 mesh keeps at most about PAGE_FACES triangles (from up to 56 000) and its
    bounding box within 4 mm and 2 % of its diagonal of the file's (a pixel of the page's
    1200 x 800 view is about 4 mm at the follow camera's 2.1 m); the second call reads the
    cache."""
    files = _visual_files(z1)
    assert len(files) >= 8
    for f in files:
        mesh = page_mesh(f)
        pts = np.vstack([v for v, _, _ in _file_parts(Path(f))])
        box = np.array([pts.min(axis=0), pts.max(axis=0)])
        diag = float(np.linalg.norm(box[1] - box[0]))
        assert mesh.faces <= 1.1 * PAGE_FACES, (f, mesh.faces)
        assert mesh.faces <= mesh.faces_in
        err = np.abs(mesh.bounds() - box).max()
        assert err <= min(0.004, 0.02 * diag), (
            f"{Path(f).name}: box moved by {err * 1e3:.2f} mm (diagonal {diag * 1e3:.0f} mm)"
        )
    big = max(files, key=lambda f: Path(f).stat().st_size)
    assert page_mesh(big).faces_in > 10 * page_mesh(big).faces  # really decimated
    cached = sorted((cache / "page_meshes").glob("*.npz"))
    assert len(cached) == len(files)
    files_before = [p.stat().st_ino for p in cached]
    again = page_mesh(big)
    assert [p.stat().st_ino for p in cached] == files_before  # read, not rewritten
    np.testing.assert_array_equal(again.parts[0].positions, page_mesh(big).parts[0].positions)


def test_a_damaged_cache_entry_is_rebuilt_with_a_warning_naming_it(z1, cache):
    f = min(_visual_files(z1), key=lambda f: Path(f).stat().st_size)
    first = page_mesh(f)
    (entry,) = (cache / "page_meshes").glob("*.npz")
    entry.write_bytes(b"not a zip file")
    with pytest.warns(CacheRebuildWarning, match=entry.name):
        rebuilt = page_mesh(f)
    assert rebuilt.faces == first.faces
    assert entry.stat().st_size > 1000


def _commands(html: str) -> list[dict]:
    """The meshcat commands embedded in a static page."""
    return [umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r'base64,([A-Za-z0-9+/=]+)"', html)]


@pytest.mark.slow
def test_a_two_robot_page_of_an_arm_embeds_each_mesh_once_and_stays_light(z1, tmp_path):
    """Two robots (a comparison) of z1, 3 s: each mesh file is in the page once (its parts in
    SSMM_MESHES), every link of both robots a placeholder that names it, no mesh file embedded
    as it is; the page is under 2.5 MB where z1's visual meshes alone are 21 MB."""
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(3.0)
    res = run(scen, make_controller("pid", z1, scen.timing.control_period), z1, progress=False)
    page = write_html({"pid": res, "nmpc": res}, z1, tmp_path / "compare.html")
    html = page.read_text()
    tables = re.findall(r"window\.SSMM_MESHES = (\{.*?\});</script>", html)
    assert len(tables) == 1
    table = json.loads(tables[0])
    files = _visual_files(z1)
    assert len(table) == len(files)  # one entry per mesh file
    positions = sum(len(parts) for parts in table.values())
    assert html.count('"position":') == positions  # no geometry outside the table
    refs = [
        c["object"]["object"]["userData"]["ssmm_mesh"]
        for c in _commands(html)
        if c["type"] == "set_object" and c["object"]["object"].get("type") == "Group"
    ]
    assert sorted(set(refs)) == sorted(table)
    assert len(refs) == 2 * len(files)  # both robots' links point at the same meshes
    objects = [c for c in _commands(html) if c["type"] == "set_object"]
    assert not any("_meshfile" in str(c["object"]["object"].get("type")) for c in objects)
    assert not any("collisions" in c["path"] for c in objects)  # no hidden copy of the robot
    full = sum(Path(f).stat().st_size for f in files)
    size = page.stat().st_size
    assert full > 20e6
    assert size < 2.5e6, f"the page is {size / 1e6:.1f} MB"
