import tomllib

import pytest

from footfall_planner.maps import MapError, load_map, parse_map, shipped_maps_dir

from conftest import MAP_FILES

FOOTPRINT_AND_MARGIN = 0.45


def test_shipped_maps_exist():
    names = {p.stem for p in MAP_FILES}
    assert {"default", "narrow_passage", "polygon_trap"} <= names
    assert shipped_maps_dir() == MAP_FILES[0].parent


def test_default_map_matches_the_brief(default_map):
    assert (default_map.start.x, default_map.start.y) == (0.0, 0.0)
    assert (default_map.goal.x, default_map.goal.y) == (4.0, 0.5)
    assert 3 <= len(default_map.obstacles.circles) <= 4
    assert all(0.2 <= c.radius <= 0.3 for c in default_map.obstacles.circles)
    # The straight line from start to goal is blocked, so the path has to go around.
    s, g = (default_map.start.x, default_map.start.y), (default_map.goal.x, default_map.goal.y)
    assert default_map.obstacles.segment_clearance(s, g) < FOOTPRINT_AND_MARGIN


def test_shipped_map_start_and_goal_are_clear(shipped_map):
    for pose in (shipped_map.start, shipped_map.goal):
        assert shipped_map.bounds.contains((pose.x, pose.y))
        assert shipped_map.obstacles.clearance((pose.x, pose.y)) >= FOOTPRINT_AND_MARGIN
    s, g = shipped_map.start, shipped_map.goal
    assert shipped_map.obstacles.segment_clearance((s.x, s.y), (g.x, g.y)) < FOOTPRINT_AND_MARGIN


BASE = """
[bounds]
x = [0.0, 5.0]
y = [-1.0, 1.0]
"""


@pytest.mark.parametrize(
    "extra, match",
    [
        ("[extras]\na = 1", "unknown keys"),
        ("[start]\nx = 1.0\ny = 0.0\n[circles]\nx = 1", "expected a table|lists"),
        ("[bounds.z]\nq = 1", "unknown keys"),
        ("[[circles]]\nx = 1.0\ny = 0.0\nradius = -0.2", "radius"),
        ("[[circles]]\nx = 1.0\ny = 0.0", "radius"),
        ("[[polygons]]\npoints = [[0, 0], [2, 0], [1, 0.5], [2, 1], [0, 1]]", "not convex"),
        ("[[polygons]]\npoints = [[0, 0], [1, 0]]", "at least 3"),
        ("[start]\nx = 1.0\ny = 'a'", "number"),
        ("[goal]\nx = 1.0\ny = 0.0\nz = 2.0", "unknown keys"),
    ],
)
def test_bad_maps_are_rejected(extra, match):
    with pytest.raises(MapError, match=match):
        parse_map(tomllib.loads(BASE + extra), "bad")


def test_frame_other_than_world_is_rejected():
    with pytest.raises(MapError, match="frame"):
        parse_map(tomllib.loads('frame = "base"\n' + BASE), "bad")


def test_bad_bounds_are_rejected():
    with pytest.raises(MapError, match="bounds"):
        parse_map(tomllib.loads("[bounds]\nx = [1.0, 0.0]\ny = [0.0, 1.0]"), "bad")
    with pytest.raises(MapError, match="bounds"):
        parse_map({}, "bad")


def test_invalid_toml_is_a_map_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[bounds\nx = 1")
    with pytest.raises(MapError, match="broken.toml"):
        load_map(path)
