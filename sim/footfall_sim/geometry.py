"""Small planar geometry helpers: sole rectangles, convex hulls, projection into a polygon."""

from __future__ import annotations

import numpy as np


def rot2(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def sole_rectangle(xy: np.ndarray, yaw: float, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Corners (4, 2) of a sole box of full ``size`` (x, y) centred at ``center`` in the sole frame."""
    hx, hy = size[0] / 2, size[1] / 2
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]) + center[:2]
    return xy[:2] + local @ rot2(yaw).T


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def inside(poly: np.ndarray, p: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``p`` is in the counter-clockwise convex polygon ``poly`` (within ``tol`` m)."""
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        e = b - a
        if (e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0])) < -tol * np.linalg.norm(e):
            return False
    return True


def project(poly: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the convex polygon nearest to ``p`` (``p`` itself when inside)."""
    if inside(poly, p):
        return np.asarray(p, dtype=float).copy()
    best, bd = None, np.inf
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        e = b - a
        s = np.clip(np.dot(p - a, e) / max(np.dot(e, e), 1e-18), 0.0, 1.0)
        q = a + s * e
        d = np.sum((p - q) ** 2)
        if d < bd:
            best, bd = q, d
    return best
