"""Random disturbed and mismatched conditions: the training set of ``ssmm-pin tune`` and the
held-out set it is judged on.

A condition is a scenario's ``[condition]`` table, ``seed`` and ``split``::

    [condition]
    seed = 100017        # a held-out seed: 100000 <= seed < 200000
    split = "held-out"   # or "training" (seeds 0 <= seed < 100000)

Loading the scenario draws, from that seed alone (:func:`draw`), the values of every key listed
in :data:`DRAWN_KEYS`, over the scenario file's: the kinds the paper's tests use, never their
values. A run folder's ``scenario.toml`` holds the table and the drawn values, so it replays the
run exactly; a key set to another value than the draw is a named error (one of the two would be
silently lost). The two splits' seed ranges are disjoint, so no held-out condition was ever
trained on.

**Ranges** (:data:`RANGES`; uniform unless said otherwise), and why:

- the path keeps the scenario's kind; circle radius 10-20 m, square side 8-14 m, lemniscate
  length 24-36 m and width 12-18 m; speed 0.35-0.65 m/s (the lemniscate's period follows from
  its length and the speed): the tests' 15 m, 10 m, 30 x 15 m and 0.5 m/s inside, the radius of
  a tighter or wider field headland;
- linear slip: 2-5 levels, each 0-0.45 m/s (the paper's range), starting at random fractions of
  the run (the first at 0);
- angular slip: amplitude 0.1-0.4 rad/s of either sign (the paper: +0.3), on from 0.15-0.8 of the
  run for 0.15 of it up to the end;
- friction: ground mu 0.3-0.9 (wet grass to asphalt), and 0-2 patches of a random named surface,
  4-10 m a side, centred on a random point of the path;
- model mismatch of the controller's model, each relative change in -0.3..+0.4 (the paper: base
  mass +0.30, arm mass +0.10, base inertia +0.30, first link +0.35);
- on MuJoCo (``[plant] engine = "mujoco"``), a rough ground of 0-15 mm RMS (the paper's tests
  are flat; our plant's ground is planar and gets none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ssmm_pin.errors import ScenarioError

#: Seed range of each split, ``[low, high)``: disjoint, so training never sees a held-out draw.
SPLITS: dict[str, tuple[int, int]] = {"training": (0, 100_000), "held-out": (100_000, 200_000)}

#: The ranges the conditions are drawn from (see the module docstring for why).
RANGES: dict[str, tuple[float, float]] = {
    "circle.radius": (10.0, 20.0),
    "square.side": (8.0, 14.0),
    "lemniscate.length": (24.0, 36.0),
    "lemniscate.width": (12.0, 18.0),
    "path.speed": (0.35, 0.65),
    "linear.levels": (2, 5),
    "linear.level": (0.0, 0.45),
    "angular.amplitude": (0.1, 0.4),
    "angular.start": (0.15, 0.8),
    "angular.min_length": (0.15, 0.15),
    "terrain.mu": (0.3, 0.9),
    "terrain.patches": (0, 2),
    "patch.size": (4.0, 10.0),
    "mismatch": (-0.3, 0.4),
    "rough_amplitude": (0.0, 0.015),
}
#: Surfaces a patch may have (ice is left out: no controller holds a 0.5 m/s circle on it).
PATCH_SURFACES = ("mud", "wet_grass", "gravel", "dry_soil", "asphalt")

#: The keys a condition draws (section -> keys); the others keep the scenario file's values.
DRAWN_KEYS: dict[str, tuple[str, ...]] = {
    "path": ("radius", "side", "length", "width", "period", "speed"),
    "disturbance": (
        "enabled",
        "linear_levels",
        "linear_times",
        "angular_amplitude",
        "angular_start",
        "angular_end",
    ),
    "terrain": ("mu", "patches", "rough_amplitude", "rough_seed"),
    "mismatch": ("enabled", "base_mass", "arm_mass", "base_inertia", "link1_length"),
}


@dataclass(frozen=True)
class Condition:
    """A scenario's ``[condition]`` table: ``seed`` (-1: none) in the range of its ``split``."""

    seed: int = -1
    split: str = "training"

    def __post_init__(self):
        if self.split not in SPLITS:
            raise ScenarioError(f"condition.split: unknown split '{self.split}' (valid: {', '.join(SPLITS)})")
        lo, hi = SPLITS[self.split]
        if self.seed != -1 and not lo <= self.seed < hi:
            raise ScenarioError(
                f"condition.seed: {self.seed} is not a {self.split} seed (valid: {lo} <= seed < {hi}; "
                f"-1 for no random condition)"
            )

    @property
    def active(self) -> bool:
        return self.seed != -1


def seeds(split: str, n: int, start: int = 0) -> list[int]:
    """``n`` seeds of ``split``, the ``start``-th one first (training: 0, 1, ...; held-out:
    100000, 100001, ...).

    Raises:
        ScenarioError: an unknown split, or more seeds than its range holds.
    """
    if split not in SPLITS:
        raise ScenarioError(f"unknown split '{split}' (valid: {', '.join(SPLITS)})")
    lo, hi = SPLITS[split]
    if n < 0 or start < 0 or lo + start + n > hi:
        raise ScenarioError(f"{split}: {n} seeds from the {start}-th do not fit its range [{lo}, {hi})")
    return list(range(lo + start, lo + start + n))


def _path_points(kind: str, path: dict, n: int = 64) -> np.ndarray:
    """Points (n, 2) [m] along one lap of the ``kind`` path with the keys ``path`` (for placing
    patches), sampled from the reference itself."""
    from ssmm_pin.reference import Circle, Lemniscate, SquarePath

    ref: Circle | Lemniscate | SquarePath
    if kind == "circle":
        ref, lap = Circle(path["radius"], path["speed"]), 2 * np.pi * path["radius"] / path["speed"]
    elif kind == "square":
        square = ref = SquarePath(path["side"], path["speed"])
        lap = 4 * (path["side"] / path["speed"] + square.turn_time)
    else:
        ref, lap = Lemniscate(path["length"], path["width"], path["period"]), path["period"]
    sample = ref.sample(np.linspace(0.0, lap, n, endpoint=False))
    return np.c_[sample.x, sample.y]


def draw(seed: int, kind: str, engine: str) -> dict[str, dict]:
    """The drawn sections of the condition ``seed`` for a ``kind`` path ("circle", "lemniscate",
    "square") in the world ``engine``: section -> {key: value} (TOML-able), see :data:`RANGES`.
    The same seed gives the same values on every machine (NumPy's PCG64)."""
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))

    def u(key: str) -> float:
        lo, hi = RANGES[key]
        return float(rng.uniform(lo, hi))

    speed = u("path.speed")
    if kind == "circle":
        path = {"radius": u("circle.radius"), "speed": speed}
    elif kind == "square":
        path = {"side": u("square.side"), "speed": speed}
    elif kind == "lemniscate":
        from ssmm_pin.reference import Lemniscate

        length, width = u("lemniscate.length"), u("lemniscate.width")
        perimeter = float(Lemniscate(length, width, 1.0).sample(np.linspace(0.0, 1.0, 2001)).s[-1])
        path = {"length": length, "width": width, "period": perimeter / speed}
    else:
        raise ScenarioError(f"condition: unknown path kind '{kind}' (valid: circle, lemniscate, square)")

    lo, hi = RANGES["linear.levels"]
    n_levels = int(rng.integers(int(lo), int(hi) + 1))
    levels = [float(v) for v in rng.uniform(*RANGES["linear.level"], n_levels)]
    cuts = np.sort(rng.uniform(0.05, 0.95, n_levels - 1))
    while n_levels > 1 and np.min(np.diff(np.r_[0.0, cuts])) < 0.02:  # no level shorter than 2 % of the run
        cuts = np.sort(rng.uniform(0.05, 0.95, n_levels - 1))
    start = u("angular.start")
    length = float(rng.uniform(RANGES["angular.min_length"][0], 1.0 - start))
    end = start + length
    disturbance = {
        "enabled": True,
        "linear_levels": levels,
        "linear_times": [0.0, *(float(c) for c in cuts)],
        "angular_amplitude": float(rng.choice([-1.0, 1.0])) * u("angular.amplitude"),
        "angular_start": start,
        "angular_end": 1.0 if end > 0.97 else end,
    }

    points = _path_points(kind, path)
    patches = []
    for i in range(int(rng.integers(int(RANGES["terrain.patches"][0]), int(RANGES["terrain.patches"][1]) + 1))):
        surface = str(rng.choice(PATCH_SURFACES))
        center = points[int(rng.integers(len(points)))]
        patches.append(
            {
                "name": f"{surface.replace('_', ' ')} patch {i + 1}",
                "surface": surface,
                "center": [float(c) for c in center],
                "size": [u("patch.size"), u("patch.size")],
            }
        )
    terrain = {
        "mu": u("terrain.mu"),
        "patches": patches,
        "rough_amplitude": u("rough_amplitude") if engine == "mujoco" else 0.0,
        "rough_seed": int(rng.integers(0, 2**31 - 1)),
    }
    mismatch = {"enabled": True, **{k: u("mismatch") for k in DRAWN_KEYS["mismatch"][1:]}}
    return {"path": path, "disturbance": disturbance, "terrain": terrain, "mismatch": mismatch}


def apply(data: dict, condition: Condition, source: str, strict: bool = True) -> dict:
    """``data`` (a parsed scenario) with ``condition``'s drawn values (:func:`draw`) in place, for
    the path kind and engine ``data`` names.

    Args:
        strict: a key of ``data`` set to another value than the draw is an error (else the
            draw replaces it: a scenario file's own values, under a condition).

    Raises:
        ScenarioError: with ``strict``, ``data`` sets a drawn key to another value than the draw.
    """
    path, plant = data.get("path", {}), data.get("plant", {})
    kind = path.get("kind", "circle") if isinstance(path, dict) else "circle"
    engine = plant.get("engine", "pinocchio") if isinstance(plant, dict) else "pinocchio"
    drawn = draw(condition.seed, kind, engine)
    for section, values in drawn.items():
        table = data.setdefault(section, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{source}: {section}: expected a table, got {table!r}")
        for key, value in values.items():
            if strict and key in table and not _same(table[key], value, section == "terrain" and key == "patches"):
                raise ScenarioError(
                    f"{source}: {section}.{key} = {table[key]!r} is drawn by [condition] seed = {condition.seed} "
                    f"(as {value!r}); set one or the other"
                )
            table[key] = value
    return data


def _same(given, drawn, patches: bool) -> bool:
    if patches:  # a saved patch has its mu too
        return (
            isinstance(given, list)
            and [{k: v for k, v in p.items() if k != "mu"} if isinstance(p, dict) else p for p in given] == drawn
        )
    return given == drawn
