"""Recorded runs as a meshcat animation: one or several robots on the same path."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.viz.meshcat.scene import HEIGHTS_NODE, TERRAIN_PATH

if TYPE_CHECKING:
    import meshcat.animation
    from numpy.typing import ArrayLike

    from ssmm_pin.model.robot import Robot
    from ssmm_pin.viz.figures import RunLike

#: Default frame rate of recorded animations [frames/s].
DEFAULT_FPS = 10.0


def arm_targets(robot: Robot, result: RunLike) -> np.ndarray:
    """World position of the arm's target at each instant of ``result`` [m]: the end effector at
    the measured base with the arm at its joint reference (on the manifold: continuous joints too)."""
    out = np.zeros((len(result["t"]), 3))
    for k, (q, arm) in enumerate(zip(result["q"], result["ref_arm"])):
        out[k] = robot.frame_position(robot.with_arm(q, arm))
    return out


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """The control instants shown at ``fps`` frames per second of simulated time."""
    period = float(t[1] - t[0]) if len(t) > 1 else 1.0
    return np.arange(0, len(t), max(1, int(round(1.0 / (fps * period)))))


def animate_scene(entries: dict, fps: float = DEFAULT_FPS) -> int:
    """One animation of several robots' runs in one scene (``entries``: name -> (RobotViewer,
    Result), all on the scene of the first viewer, same instants): reference, trails, traces,
    arm targets; returns the frame count."""
    import meshcat.animation as anim_mod
    import meshcat.transformations as tf

    viewers = [v for v, _ in entries.values()]
    first = next(iter(entries.values()))[1]
    vis = viewers[0].vis
    idx = frame_indices(first["t"], fps)
    viewers[0].add_reference(first["ref_x"], first["ref_y"])
    targets = []
    for viewer, res in entries.values():
        k_max = len(res["t"]) - 1
        viewer.add_overlays(res, np.minimum(idx, k_max))
        if "world_wheel_angle" in res.series:
            viewer.add_spokes()
        targets.append(arm_targets(viewer.robot, res))
    ground = first.series.get("world_ground")
    anim = anim_mod.Animation(default_framerate=fps)
    for frame_no, k in enumerate(idx):
        with anim.at_frame(vis, frame_no) as frame:
            for (viewer, res), tg in zip(entries.values(), targets):
                kk = min(k, len(res["t"]) - 1)
                body = res.series.get("world_body")  # a MuJoCo run: the 3D base and the wheels
                wheels = res.series.get("world_wheel_angle")
                viewer.display_in(
                    frame,
                    res["q"][kk],
                    tg[kk],
                    None if body is None else body[kk],
                    None if wheels is None else wheels[kk],
                )
            if ground is not None:  # the ground the slip carries (and its bumps with it)
                x, y, yaw = ground[min(k, len(ground) - 1)]
                frame[f"{TERRAIN_PATH}/{HEIGHTS_NODE}"].set_transform(
                    tf.translation_matrix([x, y, 0.0]) @ tf.rotation_matrix(yaw, [0, 0, 1])
                )
    vis.window.send(CompactAnimation(anim, repetitions=1000))
    return len(idx)


class CompactAnimation:
    """meshcat's ``set_animation`` command with each track sent as two float32 arrays (frame
    numbers and values), as three.js' ``KeyframeTrack`` takes them, instead of one map per key
    with float64 values: a third of the size, and float32 keeps positions to 2 um at 30 m."""

    def __init__(self, animation: meshcat.animation.Animation, play: bool = True, repetitions: int = 1):
        self.animation, self.play, self.repetitions = animation, play, repetitions

    def lower(self) -> dict:
        import umsgpack

        def f32(values: ArrayLike) -> umsgpack.Ext:  # 0x17: a Float32Array for meshcat's msgpack
            return umsgpack.Ext(0x17, np.asarray(values, dtype="<f4").ravel().tobytes())

        animations = []
        for path, clip in self.animation.clips.items():
            tracks = [
                {"name": f".{t.name}", "type": t.jstype, "times": f32(t.frames), "values": f32(t.values)}
                for t in clip.tracks.values()
            ]
            animations.append({"path": path.lower(), "clip": {"fps": clip.fps, "name": clip.name, "tracks": tracks}})
        return {
            "type": "set_animation",
            "path": "",
            "animations": animations,
            "options": {"play": self.play, "repetitions": self.repetitions},
        }
