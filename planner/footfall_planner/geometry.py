"""Planar geometry: poses, obstacles and exact clearance computations."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

Point = tuple[float, float]


@dataclass(frozen=True)
class Pose:
    """A planar pose in the world frame (metres, radians)."""

    x: float
    y: float
    yaw: float = 0.0

    def distance(self, other: "Pose") -> float:
        """Euclidean distance between the positions."""
        return math.hypot(self.x - other.x, self.y - other.y)


@dataclass(frozen=True)
class Circle:
    """A circular obstacle."""

    x: float
    y: float
    radius: float

    def distance(self, p: Point) -> float:
        """Signed distance from ``p`` to the circle's boundary (negative inside)."""
        return math.hypot(p[0] - self.x, p[1] - self.y) - self.radius

    def segment_distance(self, a: Point, b: Point) -> float:
        """Signed distance from segment ``ab`` to the circle's boundary."""
        return point_segment_distance((self.x, self.y), a, b) - self.radius


@dataclass(frozen=True)
class Polygon:
    """A simple polygon obstacle (convex or not), vertices in order, implicitly closed."""

    points: tuple[Point, ...]

    def __post_init__(self) -> None:
        if len(self.points) < 3:
            raise ValueError("a polygon needs at least 3 points")

    def edges(self):
        """Yield the polygon's edges as point pairs."""
        n = len(self.points)
        for i in range(n):
            yield self.points[i], self.points[(i + 1) % n]

    def is_convex(self) -> bool:
        """True if the vertices, in either order, make a convex, non-self-intersecting polygon."""
        n = len(self.points)
        sign = 0.0
        turning = 0.0
        for i in range(n):
            a, b, c = self.points[i - 1], self.points[i], self.points[(i + 1) % n]
            cross = _orient(a, b, c)
            if cross != 0.0:
                if sign != 0.0 and (cross > 0) != (sign > 0):
                    return False
                sign = cross
            turning += wrap_angle(math.atan2(c[1] - b[1], c[0] - b[0]) - math.atan2(b[1] - a[1], b[0] - a[0]))
        return sign != 0.0 and abs(abs(turning) - 2 * math.pi) < 1e-6

    def contains(self, p: Point) -> bool:
        """True if ``p`` is inside the polygon (even-odd rule)."""
        x, y = p
        inside = False
        for (x1, y1), (x2, y2) in self.edges():
            if (y1 > y) != (y2 > y):
                xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
                if xc > x:
                    inside = not inside
        return inside

    def distance(self, p: Point) -> float:
        """Signed distance from ``p`` to the polygon's boundary (negative inside)."""
        d = min(point_segment_distance(p, a, b) for a, b in self.edges())
        return -d if self.contains(p) else d

    def segment_distance(self, a: Point, b: Point) -> float:
        """Signed distance from segment ``ab`` to the polygon (negative if an end is inside)."""
        if self.contains(a) or self.contains(b):
            return -min(
                min(point_segment_distance(a, c, d), point_segment_distance(b, c, d))
                for c, d in self.edges()
            )
        return min(segment_segment_distance(a, b, c, d) for c, d in self.edges())


@dataclass(frozen=True)
class Obstacles:
    """The obstacles of a map."""

    circles: tuple[Circle, ...] = field(default_factory=tuple)
    polygons: tuple[Polygon, ...] = field(default_factory=tuple)

    def __len__(self) -> int:
        return len(self.circles) + len(self.polygons)

    def all(self):
        """All obstacles, circles first."""
        return (*self.circles, *self.polygons)

    def clearance(self, p: Point) -> float:
        """Signed distance from ``p`` to the nearest obstacle (``inf`` without obstacles)."""
        return min((o.distance(p) for o in self.all()), default=math.inf)

    def segment_clearance(self, a: Point, b: Point) -> float:
        """Exact signed distance from segment ``ab`` to the nearest obstacle."""
        return min((o.segment_distance(a, b) for o in self.all()), default=math.inf)

    def nearest(self, p: Point):
        """The obstacle nearest to ``p`` and its index in :meth:`all`, or ``(None, -1)``."""
        best, index = None, -1
        for i, o in enumerate(self.all()):
            if best is None or o.distance(p) < best.distance(p):
                best, index = o, i
        return best, index


@dataclass(frozen=True)
class Bounds:
    """Axis-aligned bounds of the plannable area."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def __post_init__(self) -> None:
        if not (self.xmin < self.xmax and self.ymin < self.ymax):
            raise ValueError(f"empty bounds {self}")

    def contains(self, p: Point) -> bool:
        """True if ``p`` lies within the bounds (inclusive)."""
        return self.xmin <= p[0] <= self.xmax and self.ymin <= p[1] <= self.ymax


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    """Distance from point ``p`` to segment ``ab``."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    den = dx * dx + dy * dy
    t = 0.0 if den == 0.0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / den))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


def _orient(a: Point, b: Point, c: Point) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """True if segments ``ab`` and ``cd`` intersect (touching counts)."""
    o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
    if ((o1 > 0 and o2 < 0) or (o1 < 0 and o2 > 0)) and ((o3 > 0 and o4 < 0) or (o3 < 0 and o4 > 0)):
        return True
    return (
        point_segment_distance(c, a, b) == 0.0
        or point_segment_distance(d, a, b) == 0.0
        or point_segment_distance(a, c, d) == 0.0
        or point_segment_distance(b, c, d) == 0.0
    )


def segment_segment_distance(a: Point, b: Point, c: Point, d: Point) -> float:
    """Distance between segments ``ab`` and ``cd`` (0 if they intersect)."""
    if segments_intersect(a, b, c, d):
        return 0.0
    return min(
        point_segment_distance(a, c, d),
        point_segment_distance(b, c, d),
        point_segment_distance(c, a, b),
        point_segment_distance(d, a, b),
    )


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def mean_angle(a: float, b: float) -> float:
    """Circular mean of two angles."""
    return math.atan2(math.sin(a) + math.sin(b), math.cos(a) + math.cos(b))


def polyline_distance(p: Point, points: list[Point]) -> float:
    """Distance from ``p`` to the polyline through ``points``."""
    if not points:
        return math.inf
    if len(points) == 1:
        return math.hypot(p[0] - points[0][0], p[1] - points[0][1])
    return min(point_segment_distance(p, a, b) for a, b in zip(points, points[1:]))
