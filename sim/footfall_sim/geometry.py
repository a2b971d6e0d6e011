"""Small planar geometry helpers: sole rectangles, convex hulls, projection into a polygon.

They run every simulation step on one or two rectangles: plain floats where numpy would only add
call overhead, numpy where its result differs in the last bit (``@``, ``np.dot``: BLAS, with FMA).
"""

from __future__ import annotations

import math

import numpy as np


def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float, the same result (NaN kept, ``clip(-0.0, 0.0, 1.0)`` is 0.0)."""
    if x != x:
        return x
    x = x if x > lo else lo
    return x if x < hi else hi


def rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def sole_corners(center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Corners (4, 2) of a sole box of full ``size`` (x, y) centred at ``center``, in the sole frame."""
    hx, hy = size[0] / 2, size[1] / 2
    return np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]) + center[:2]


def place(corners: np.ndarray, xy: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """``corners`` (sole frame) in the world for a sole at ``xy`` turned by ``rot`` (``rot2(yaw)``)."""
    return xy[:2] + corners @ rot.T


def sole_rectangle(xy: np.ndarray, yaw: float, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """World corners (4, 2) of a sole box (``sole_corners``) at ``xy`` turned by ``yaw``."""
    return place(sole_corners(center, size), xy, rot2(yaw))


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain)."""
    pts = sorted(np.asarray(points, dtype=float).tolist())
    if len(pts) <= 2:
        return np.array(pts)

    def chain(seq):
        out = []
        for p in seq:
            # Pop while (o, a, p) does not turn left: cross(a - o, p - o) <= 0.
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    return np.array(chain(pts)[:-1] + chain(reversed(pts))[:-1])


def inside(poly: np.ndarray, p: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``p`` is in the counter-clockwise convex polygon ``poly`` (within ``tol`` >= 0 m)."""
    pts = np.asarray(poly).tolist()
    px, py = float(p[0]), float(p[1])
    n = len(pts)
    for i in range(n):
        (ax, ay), (bx, by) = pts[i], pts[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        c = ex * (py - ay) - ey * (px - ax)
        # The edge's length only matters on the outer side.
        if c < 0 and c < -tol * np.linalg.norm(np.array([ex, ey])):
            return False
    return True


def project(poly: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the convex polygon nearest to ``p`` (``p`` itself when inside)."""
    if inside(poly, p):
        return np.array(p, dtype=float)
    pts = np.asarray(poly).tolist()
    px, py = float(p[0]), float(p[1])
    best, bd = None, math.inf
    n = len(pts)
    for i in range(n):
        (ax, ay), (bx, by) = pts[i], pts[(i + 1) % n]
        e = np.array([bx - ax, by - ay])
        s = clip(float(np.dot(np.array([px - ax, py - ay]), e)) / max(float(np.dot(e, e)), 1e-18), 0.0, 1.0)
        qx, qy = ax + s * (bx - ax), ay + s * (by - ay)
        d = (px - qx) * (px - qx) + (py - qy) * (py - qy)
        if d < bd:
            best, bd = (qx, qy), d
    return None if best is None else np.array(best)
