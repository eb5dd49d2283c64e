"""``evaluate.py --viewer SCENE``: a scene's episodes replayed in MuJoCo's interactive viewer.

While the evaluation runs, :class:`ReplayRecorder` (a frame hook, like ``video.VideoRecorder``)
keeps the joint positions of replica 0 of the scene, one frame every 20 ms of simulated time.
Afterwards :func:`replay` opens ``mujoco.viewer`` once per framework and plays that framework's
episode at real time, the planned path drawn as small spheres just above the table; closing the
window moves on to the next framework.

The viewer needs a screen: :func:`display_problem` says why there is none before any episode
runs, so that the command can stop at once.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

# The planned path's markers: radius (m) and height above the table top (m).
MARKER_RADIUS = 0.004
MARKER_HEIGHT = 0.002

_VIEWER_PROBE = "import glfw, sys; sys.exit(0 if glfw.init() else 1)"


def display_problem() -> str | None:
    """Why MuJoCo's viewer cannot open a window here, or None where it can (a GLFW window
    system answered in a fresh process)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display: neither DISPLAY nor WAYLAND_DISPLAY is set"
    try:
        probe = subprocess.run([sys.executable, "-c", _VIEWER_PROBE], capture_output=True, timeout=60)
    except subprocess.TimeoutExpired:
        return "no display: the window system did not answer within 60 s"
    if probe.returncode != 0:
        return "no display: GLFW could not start a window system"
    return None


class ReplayRecorder:
    """A frame hook that keeps the model, and a copy of ``qpos`` with the simulated time at every
    call."""

    def __init__(self):
        self.model = None
        self.frames: list[np.ndarray] = []
        self.times: list[float] = []

    def __call__(self, model, data) -> None:
        self.model = model
        self.frames.append(data.qpos.copy())
        self.times.append(float(data.time))

    def intervals(self) -> np.ndarray:
        """Simulated seconds from each frame to the next; the last, back to the first, as the one
        before it."""
        gaps = np.diff(self.times)
        return np.append(gaps, gaps[-1] if len(gaps) else 0.0)


def _draw_path(scene, path, table_top: float) -> None:
    import mujoco

    scene.ngeom = 0
    for x, y in path[: scene.maxgeom]:
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            mujoco.mjtGeom.mjGEOM_SPHERE,
            np.array([MARKER_RADIUS, 0.0, 0.0]),
            np.array([x, y, table_top + MARKER_HEIGHT]),
            np.eye(3).reshape(-1),
            np.array([0.1, 0.4, 1.0, 0.8], np.float32),
        )
        scene.ngeom += 1


def replay(episodes: dict[str, tuple[ReplayRecorder, list]], speed: float = 1.0) -> None:
    """Play each recorded episode ({label: (recorder, planned path [P, 2])}) in its own viewer
    window, looping until the window is closed."""
    import mujoco
    import mujoco.viewer

    for label, (recorder, path) in episodes.items():
        if recorder.model is None:
            continue
        model = recorder.model
        data = mujoco.MjData(model)
        table_top = _table_top(model)
        print(f"viewer: {label}, {len(recorder.frames)} frames; close the window to go on")
        with mujoco.viewer.launch_passive(model, data) as viewer:
            with viewer.lock():
                _draw_path(viewer.user_scn, np.asarray(path, float).reshape(-1, 2), table_top)
            intervals = recorder.intervals()
            index = 0
            while viewer.is_running():
                began = time.perf_counter()
                with viewer.lock():
                    data.qpos[:] = recorder.frames[index]
                    mujoco.mj_forward(model, data)
                viewer.sync()
                time.sleep(max(0.0, intervals[index] / speed - (time.perf_counter() - began)))
                index = (index + 1) % len(recorder.frames)


def _table_top(model) -> float:
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return float(data.geom_xpos[model.geom("table").id][2])  # the table is a plane
