"""Offscreen frames of the walk (needs an OpenGL backend: ``MUJOCO_GL=egl`` or ``osmesa``).

``footfall_sim/__init__.py`` picks ``egl`` when ``MUJOCO_GL`` is unset and there is no display;
:func:`gl_available` tells whether a context can be made (the tests skip with its reason).
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np


def gl_available() -> tuple[bool, str]:
    """Whether an offscreen MuJoCo renderer can be created here, and why not."""
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1 1 0.1' type='plane'/></worldbody></mujoco>")
    try:
        r = mujoco.Renderer(m, 16, 16)
        r.close()
        return True, f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}"
    except Exception as e:  # noqa: BLE001 - any backend failure means: no rendering
        return False, f"no OpenGL backend (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): {type(e).__name__}: {e}"


class FrameGrabber:
    """A renderer with a free camera following the robot's base from its side, framed for a
    robot whose CoM walks ``com_height`` above the floor (HRP-2's 0.814 m: 2.6 m away, 0.55 m up)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, com_height: float = 0.814):
        self.model = model
        self.r = mujoco.Renderer(model, height, width)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.scale = com_height / 0.814
        self.cam.distance = 2.6 * self.scale
        self.cam.azimuth = 120.0
        self.cam.elevation = -12.0

    def grab(self, d: mujoco.MjData, body: int) -> np.ndarray:
        self.cam.lookat[:] = [d.xpos[body][0], d.xpos[body][1], 0.55 * self.scale]
        self.r.update_scene(d, camera=self.cam)
        return self.r.render().copy()

    def close(self) -> None:
        self.r.close()


def save_strip(frames: list[np.ndarray], path: str | Path) -> None:
    """The frames side by side in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    gap = np.full((frames[0].shape[0], 4, 3), 255, dtype=np.uint8)
    parts = []
    for i, f in enumerate(frames):
        if i:
            parts.append(gap)
        parts.append(f)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(str(path), np.concatenate(parts, axis=1))
