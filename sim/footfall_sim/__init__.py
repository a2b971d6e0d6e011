"""Footfall's HRP-2 in MuJoCo: model generator, low-level controller, player, Zenoh robot node."""

import os as _os

# MuJoCo reads MUJOCO_GL when it is imported: default to EGL (headless) without a display.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"
