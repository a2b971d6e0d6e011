"""The measured CoP's metrics, one simulation step at a time, shared by ``play`` and the robot
node: the fraction of steps whose CoP (both soles' force/torque sensors) lies in the convex hull of
the loaded soles, and its RMS error against a reference ZMP."""

from __future__ import annotations

import math

import numpy as np

from . import geometry
from .model import SOLES


class CopMetrics:
    """``liftoff_force`` (N): a sole is loaded above it; ``tolerance`` (m): how far outside the
    hull a CoP still counts as inside. A step with no loaded sole or no CoP counts as outside."""

    def __init__(self, foot_center: np.ndarray, foot_size: np.ndarray, liftoff_force: float = 20.0,
                 tolerance: float = 0.001):
        self.foot_center, self.foot_size = foot_center, foot_size
        self.corners = geometry.sole_corners(foot_center, foot_size)
        self.liftoff_force, self.tolerance = liftoff_force, tolerance
        self.steps = self.inside = 0
        self.err2 = {"zmp": 0.0, "multibody": 0.0}
        self.n = {"zmp": 0, "multibody": 0}

    def add(self, w: dict, p: np.ndarray, zmp: np.ndarray | None = None, multibody: np.ndarray | None = None) -> None:
        """One step: the sole wrenches ``w`` (``controller.sole_wrenches``), the measured CoP ``p``
        (NaN when unloaded) and the references to compare it with, if known at this time."""
        self.steps += 1
        px, py = float(p[0]), float(p[1])
        if not (math.isfinite(px) and math.isfinite(py)):
            return
        pts = [geometry.place(self.corners, w[s]["pos"], geometry.rot2(math.atan2(w[s]["R"][1, 0], w[s]["R"][0, 0])))
               for s in SOLES if w[s]["fz"] > self.liftoff_force]
        if pts:
            hull = geometry.convex_hull(np.concatenate(pts))
            if geometry.inside(hull, p, 0.0) or np.linalg.norm(geometry.project(hull, p) - p) <= self.tolerance:
                self.inside += 1
        for name, ref in (("zmp", zmp), ("multibody", multibody)):
            if ref is not None:
                rx, ry = float(ref[0]), float(ref[1])
                if math.isfinite(rx) and math.isfinite(ry):
                    self.err2[name] += (px - rx) * (px - rx) + (py - ry) * (py - ry)
                    self.n[name] += 1

    def in_sole_fraction(self) -> float:
        return self.inside / max(self.steps, 1)

    def rms(self, name: str = "zmp", per_axis: bool = True) -> float | None:
        """RMS of the CoP error against reference ``name``: per axis, or of the 2-D norm."""
        if not self.n[name]:
            return None
        return math.sqrt(self.err2[name] / self.n[name] / (2 if per_axis else 1))
