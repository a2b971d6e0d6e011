import math
import random

import pytest

from footfall_planner.geometry import (
    Circle,
    Obstacles,
    Polygon,
    mean_angle,
    point_segment_distance,
    polyline_distance,
    segment_segment_distance,
    wrap_angle,
)

SQUARE = Polygon(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)))


def test_circle_distance_signed():
    c = Circle(1.0, 2.0, 0.5)
    assert c.distance((1.0, 3.0)) == pytest.approx(0.5)
    assert c.distance((1.0, 2.0)) == pytest.approx(-0.5)


def test_polygon_distance_inside_outside():
    assert SQUARE.distance((0.5, 0.5)) == pytest.approx(-0.5)
    assert SQUARE.distance((2.0, 0.5)) == pytest.approx(1.0)
    assert SQUARE.distance((2.0, 2.0)) == pytest.approx(math.sqrt(2))


def test_convexity():
    assert SQUARE.is_convex()
    assert Polygon(tuple(reversed(SQUARE.points))).is_convex()
    assert not Polygon(((0, 0), (2, 0), (1, 0.5), (2, 1), (0, 1))).is_convex()
    star = tuple((math.cos(4 * math.pi * k / 5), math.sin(4 * math.pi * k / 5)) for k in range(5))
    assert not Polygon(star).is_convex()
    assert not Polygon(((0, 0), (1, 0), (2, 0))).is_convex()


def _sampled_segment_clearance(obstacles, a, b, n=1000):
    return min(
        obstacles.clearance((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)) for k in range(n + 1)
    )


def test_segment_clearance_matches_dense_sampling():
    rng = random.Random(3)
    obstacles = Obstacles((Circle(0.0, 0.0, 0.4), Circle(2.0, 1.0, 0.2)), (SQUARE, Polygon(((3, -1), (4, -1), (3.5, 0)))))
    for _ in range(150):
        a = (rng.uniform(-2, 5), rng.uniform(-2, 3))
        b = (rng.uniform(-2, 5), rng.uniform(-2, 3))
        exact = obstacles.segment_clearance(a, b)
        sampled = _sampled_segment_clearance(obstacles, a, b)
        if sampled >= 0:
            assert exact == pytest.approx(sampled, abs=4e-3)
        else:
            assert exact <= 1e-12


def test_segment_through_polygon_has_no_clearance():
    assert SQUARE.segment_distance((-1.0, 0.5), (2.0, 0.5)) == 0.0
    assert segment_segment_distance((0, 0), (1, 1), (0, 1), (1, 0)) == 0.0
    assert segment_segment_distance((0, 0), (1, 0), (0, 1), (1, 1)) == pytest.approx(1.0)


def test_point_segment_and_polyline():
    assert point_segment_distance((0.5, 1.0), (0, 0), (1, 0)) == pytest.approx(1.0)
    assert point_segment_distance((2.0, 0.0), (0, 0), (1, 0)) == pytest.approx(1.0)
    assert polyline_distance((1.0, 0.5), [(0, 0), (2, 0), (2, 2)]) == pytest.approx(0.5)


def test_angles():
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert abs(mean_angle(3.1, -3.1)) == pytest.approx(math.pi)
    assert mean_angle(0.2, 0.4) == pytest.approx(0.3)
