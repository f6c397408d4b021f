"""Light meshes for the pages: each URDF mesh decimated once (cached on disk), sent once per page
and shared by every robot and link that shows it.

The arms' visual meshes are made for rendering up close (z1: 21 MB of Collada, 250 000
triangles); a robot seen from 2.5 m covers 0.6-3 % of the window, where a pixel is about 5 mm.
:func:`page_mesh` keeps at most :data:`PAGE_FACES` triangles of each mesh file (quadric
decimation, fast-simplification through trimesh), per material part in proportion to its size,
and splits the vertices at creases sharper than :data:`CREASE_ANGLE` so that the page's smooth
normals keep flat faces flat. A Collada file keeps its materials as three.js' ColladaLoader
builds them (type, colour, specular, shininess, emission, opacity, sides).

In a scene, a mesh is a placeholder (an empty ``Group`` whose ``userData.ssmm_mesh`` names it) and
:class:`MeshTable`'s script, placed before meshcat's viewer is created, fills each placeholder
with the shared geometry when meshcat sets it (``meshes.js``).
"""

from __future__ import annotations

import base64
import functools
import hashlib
import json
import os
import uuid
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ssmm_pin.errors import CacheRebuildWarning
from ssmm_pin.files import cache_root

#: Most triangles kept of one mesh file (all its parts).
PAGE_FACES = 4000
#: Vertices are split where neighbouring faces meet at more than this angle [rad].
CREASE_ANGLE = float(np.radians(30.0))
#: Bumped when the cached files' content changes.
_FORMAT = 1
#: The Collada namespace.
_NS = "{http://www.collada.org/2005/11/COLLADASchema}"


class UnsupportedMesh(Exception):
    """A mesh :func:`page_mesh` does not reproduce (textures, vertex colours, no triangles): the
    page embeds that file as it is (internal; never reaches a user)."""


@dataclass(frozen=True)
class PagePart:
    """One material's triangles of a page mesh.

    Args:
        positions: vertices (n, 3) in the mesh file's frame [m] (float32).
        faces: vertex indices (m, 3) (uint32).
        material: the Collada material as ColladaLoader builds it (``type``: phong / lambert /
            basic; ``color``, ``specular``, ``emissive``: RGB in 0..1 or absent; ``shininess``;
            ``opacity``; ``double_sided``), or None for a file without materials (STL, OBJ).
    """

    positions: np.ndarray
    faces: np.ndarray
    material: dict | None


@dataclass(frozen=True)
class PageMesh:
    """A mesh file as the page shows it: ``key`` names it in the page, ``faces_in`` is the
    file's triangle count."""

    key: str
    parts: tuple[PagePart, ...]
    faces_in: int

    @property
    def faces(self) -> int:
        """Triangles kept."""
        return sum(len(p.faces) for p in self.parts)

    def bounds(self) -> np.ndarray:
        """The axis-aligned box (2, 3) of the kept vertices [m]."""
        pts = np.vstack([p.positions for p in self.parts])
        return np.array([pts.min(axis=0), pts.max(axis=0)])


def _color(node: ET.Element | None) -> list[float] | None:
    c = node.find(f"{_NS}color") if node is not None else None
    return None if c is None or not c.text else [float(x) for x in c.text.split()[:4]]


def _float(node: ET.Element | None) -> float | None:
    f = node.find(f"{_NS}float") if node is not None else None
    return None if f is None or not f.text else float(f.text)


def _material(effect_node: ET.Element) -> dict:
    """A Collada effect as three.js' ColladaLoader turns it into a material (its rules: only the
    parameters the file states; opacity from ``<transparent>`` and ``<transparency>``)."""
    technique = next(iter(effect_node.iter(f"{_NS}technique")), None)
    shader = None
    if technique is not None:
        shader = next((c for c in technique if c.tag[len(_NS) :] in ("phong", "blinn", "lambert", "constant")), None)
    if shader is None:
        raise UnsupportedMesh("no common-profile shader")
    if any(True for _ in shader.iter(f"{_NS}texture")):
        raise UnsupportedMesh("textured material")
    kind = shader.tag[len(_NS) :]
    out: dict = {"type": {"phong": "phong", "blinn": "phong", "lambert": "lambert"}.get(kind, "basic")}
    diffuse = _color(shader.find(f"{_NS}diffuse"))
    if diffuse is not None:
        out["color"] = diffuse[:3]
    specular, emission = _color(shader.find(f"{_NS}specular")), _color(shader.find(f"{_NS}emission"))
    if specular is not None and out["type"] == "phong":
        out["specular"] = specular[:3]
    if emission is not None and out["type"] != "basic":
        out["emissive"] = emission[:3]
    shininess = _float(shader.find(f"{_NS}shininess"))
    if shininess and out["type"] == "phong":
        out["shininess"] = shininess
    transparent, transparency = shader.find(f"{_NS}transparent"), _float(shader.find(f"{_NS}transparency"))
    opacity = 1.0
    if transparent is not None or transparency is not None:
        color = _color(transparent) if transparent is not None else None
        color = color if color is not None else [1.0, 1.0, 1.0, 1.0]
        t = transparency if transparency is not None else 1.0
        mode = transparent.get("opaque", "A_ONE") if transparent is not None else "A_ONE"
        opacity = {
            "A_ONE": color[3] * t,
            "RGB_ZERO": 1 - color[0] * t,
            "A_ZERO": 1 - color[3] * t,
            "RGB_ONE": color[0] * t,
        }.get(mode, 1.0)
    out["opacity"] = float(opacity)
    sided = next(iter(effect_node.iter(f"{_NS}double_sided")), None)
    out["double_sided"] = bool(sided is not None and sided.text and sided.text.strip() == "1")
    return out


def _collada_parts(path: Path) -> list[tuple[np.ndarray, np.ndarray, dict | None]]:
    """A Collada file's triangles in its frame (node transforms applied, as meshcat merges them),
    grouped by material."""
    import collada

    doc = collada.Collada(str(path), ignore=[collada.common.DaeUnsupportedError, collada.common.DaeBrokenRefError])
    if ET.parse(path).getroot().find(f"{_NS}library_images/{_NS}image") is not None:
        raise UnsupportedMesh("images")
    triangles = (collada.triangleset.BoundTriangleSet, collada.polylist.BoundPolylist, collada.polygons.BoundPolygons)
    groups: dict[str, tuple[list, list, dict]] = {}
    for bound in doc.scene.objects("geometry"):
        for prim in bound.primitives():
            if not isinstance(prim, triangles):
                continue  # lines: meshcat draws a Collada file's triangles only
            if hasattr(prim, "triangleset"):
                prim = prim.triangleset()
            if getattr(prim, "material", None) is None or getattr(prim.material, "effect", None) is None:
                raise UnsupportedMesh("a primitive without a material")
            if "COLOR" in getattr(prim.original, "sources", {}) and prim.original.sources["COLOR"]:
                raise UnsupportedMesh("vertex colours")
            key = prim.material.id
            if key not in groups:
                groups[key] = ([], [], _material(prim.material.effect.xmlnode))
            verts, faces, _ = groups[key]
            offset = sum(len(v) for v in verts)
            verts.append(np.asarray(prim.vertex, dtype=float).reshape(-1, 3))
            faces.append(np.asarray(prim.vertex_index, dtype=np.int64).reshape(-1, 3) + offset)
    return [(np.vstack(v), np.vstack(f), m) for v, f, m in groups.values() if v]


def _file_parts(path: Path) -> list[tuple[np.ndarray, np.ndarray, dict | None]]:
    if path.suffix.lower() == ".dae":
        return _collada_parts(path)
    import trimesh

    mesh: Any = trimesh.load(str(path), force="mesh", process=False)
    return [(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64), None)]


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    """``vertices`` (n, 3) and ``faces`` (m, 3) with duplicate vertices merged, at most about
    ``target`` triangles (quadric decimation; a mesh already below it is kept), split at creases
    (:data:`CREASE_ANGLE`): float32 positions and uint32 faces."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=True)
    if len(mesh.faces) > target:
        small = mesh.simplify_quadric_decimation(face_count=max(int(target), 4))
        if len(small.faces) >= 4:
            mesh = small
    if len(mesh.faces) and len(mesh.face_adjacency):
        mesh = trimesh.graph.smooth_shade(mesh, angle=CREASE_ANGLE, facet_minarea=None)
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


def _cache_path(path: Path, max_faces: int) -> Path:
    digest = hashlib.sha256(path.read_bytes())
    digest.update(f"{_FORMAT}:{max_faces}:{CREASE_ANGLE:.6f}".encode())
    return cache_root() / "page_meshes" / f"{digest.hexdigest()[:24]}.npz"


def _load_cached(cached: Path) -> PageMesh | None:
    try:
        with np.load(cached, allow_pickle=False) as data:
            info = json.loads(str(data["info"]))
            parts = tuple(PagePart(data[f"p{k}"], data[f"f{k}"], m) for k, m in enumerate(info["materials"]))
    except (OSError, KeyError, ValueError) as exc:  # damaged (a full disk) or foreign: rebuilt
        warnings.warn(f"cache entry {cached}: unreadable ({exc}); rebuilding it", CacheRebuildWarning, 3)
        return None
    return PageMesh(info["key"], parts, int(info["faces_in"]))


def page_mesh(path: str | Path, max_faces: int = PAGE_FACES) -> PageMesh:
    """The mesh file ``path`` as the pages show it, decimated once and then read from the cache
    (``$SSMM_PIN_CACHE/page_meshes/``, keyed by the file's content and ``max_faces``).

    Returns:
        The decimated mesh, with its key and the file's triangle count.

    Raises:
        UnsupportedMesh: a file this does not reproduce (the page then embeds it as it is).
    """
    from ssmm_pin.dynamics.cache import enforce_limit, touch

    path = Path(path)
    cached = _cache_path(path, max_faces)
    if cached.is_file():
        found = _load_cached(cached)
        if found is not None:
            touch(cached)  # its last use, for the cache's size limit
            return found
    raw = _file_parts(path)
    faces_in = sum(len(f) for _, f, _ in raw)
    if faces_in == 0:
        raise UnsupportedMesh("no triangles")
    parts = []
    for verts, faces, material in raw:
        share = max(int(round(max_faces * len(faces) / faces_in)), min(len(faces), 100))
        pos, tri = decimate(verts, faces, share)
        if len(tri):
            parts.append(PagePart(pos, tri, material))
    mesh = PageMesh(cached.stem, tuple(parts), faces_in)
    cached.parent.mkdir(parents=True, exist_ok=True)
    tmp = cached.with_name(f".{cached.stem}-{os.getpid()}-{uuid.uuid4().hex[:8]}.npz")
    arrays: dict[str, Any] = {f"p{k}": p.positions for k, p in enumerate(parts)} | {
        f"f{k}": p.faces for k, p in enumerate(parts)
    }
    info = {"key": mesh.key, "faces_in": faces_in, "materials": [p.material for p in parts]}
    arrays["info"] = np.array(json.dumps(info))
    np.savez(tmp, **arrays)
    tmp.replace(cached)
    enforce_limit(keep=(cached,))
    return mesh


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")


class MeshTable:
    """The light meshes of one page: each added once (by content), however many robots and
    links show it; :meth:`script` embeds them."""

    def __init__(self, max_faces: int = PAGE_FACES):
        self.max_faces = max_faces
        self.meshes: dict[str, PageMesh] = {}
        self._by_path: dict[str, PageMesh | None] = {}

    def add(self, path: str | Path) -> str | None:
        """The key of the mesh file ``path`` in this table (decimated or read from the cache), or
        None when the page must embed the file as it is.

        Returns:
            The key, or None.
        """
        name = str(Path(path).resolve())
        if name not in self._by_path:
            try:
                mesh: PageMesh | None = page_mesh(name, self.max_faces)
            except UnsupportedMesh:
                mesh = None
            self._by_path[name] = mesh
            if mesh is not None:
                self.meshes.setdefault(mesh.key, mesh)
        found = self._by_path[name]
        return None if found is None else found.key

    def data(self) -> dict:
        """The meshes as ``meshes.js`` reads them: key -> parts (base64 little-endian float32
        positions, uint16 or uint32 indices, material).

        Returns:
            Key -> parts.
        """
        out = {}
        for key, mesh in self.meshes.items():
            parts = []
            for p in mesh.parts:
                small = len(p.positions) < 65536
                parts.append(
                    {
                        "position": _b64(p.positions.astype("<f4")),
                        "index": _b64(p.faces.astype("<u2" if small else "<u4")),
                        "index16": small,
                        "material": p.material,
                    }
                )
            out[key] = parts
        return out

    def script(self) -> str:
        """The ``<script>`` blocks that must run after meshcat's ``main.min.js`` and before its
        viewer is created: the meshes and the code that fills the placeholders.

        Returns:
            The HTML text of the blocks.
        """
        js = Path(__file__).with_name("meshes.js").read_text()
        return f"<script>window.SSMM_MESHES = {json.dumps(self.data())};</script>\n<script>\n{js}\n</script>\n"


@functools.cache
def _placeholder_class():
    import meshcat.geometry as mg

    class MeshPlaceholder(mg.Object):
        """An empty ``Group`` that names a mesh of the page's table (filled by ``meshes.js``)."""

        def __init__(self, key: str, material: dict | None) -> None:
            mg.SceneElement.__init__(self)
            self.key, self.override = key, material

        def lower(self) -> dict:
            return {
                "metadata": {"version": 4.5, "type": "Object"},
                "geometries": [],
                "materials": [],
                "object": {
                    "uuid": self.uuid,
                    "type": "Group",
                    "userData": {"ssmm_mesh": self.key, "ssmm_material": self.override},
                },
            }

    return MeshPlaceholder


def placeholder(key: str, material: dict | None):
    """A meshcat scene element for the mesh ``key`` of a :class:`MeshTable`: an empty group that
    ``meshes.js`` fills; ``material`` overrides the file's (``{"color": 0xRRGGBB, "opacity": o}``,
    the URDF's colour as pinocchio gives it) or is None (the file's materials)."""
    return _placeholder_class()(key, material)
