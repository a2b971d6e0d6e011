import json
import math

import pytest

from footfall_planner.geometry import Circle, Obstacles, Polygon, Pose
from footfall_planner.messages import (
    Headers,
    MessageError,
    SchemaSet,
    find_schema_dir,
    goal_from_message,
    goal_message,
    obstacle_map_message,
    obstacles_from_message,
    pose_from_state,
    strict_loads,
    waypoints_message,
)
from footfall_planner.planning import Planner, PlannerConfig

from conftest import SCHEMA_DIR


def state(x=0.0, y=0.0, lyaw=0.0, ryaw=0.0, frame="world"):
    foot = {"x": 0.0, "y": 0.0, "z": 0.0, "yaw": 0.0}
    return {
        "header": {"stamp": 1.0, "frame": frame, "seq": 0},
        "t": 1.0,
        "com": {"x": x, "y": y, "z": 0.814, "vx": 0.0, "vy": 0.0, "ax": 0.0, "ay": 0.0},
        "cop": {"x": x, "y": y},
        "left_foot": dict(foot, x=x, y=y + 0.1, yaw=lyaw),
        "right_foot": dict(foot, x=x, y=y - 0.1, yaw=ryaw),
        "support": "double",
        "mode": "standing",
    }


def test_schema_dir_is_found_in_the_repository():
    assert find_schema_dir() == SCHEMA_DIR


def test_schema_dir_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("FOOTFALL_SCHEMA_DIR", str(tmp_path))
    assert find_schema_dir() == tmp_path
    with pytest.raises(FileNotFoundError, match="goal.schema.json"):
        SchemaSet()


@pytest.mark.parametrize("text", ["NaN", '{"x": NaN}', '{"x": Infinity}', '{"x": -Infinity}', '{"x": 1e999}', "[1, {\"a\": [1e400]}]"])
def test_non_finite_numbers_are_rejected(text):
    with pytest.raises(MessageError, match="non-finite"):
        strict_loads(text)


@pytest.mark.parametrize("payload", [b"{", b"\xff\xfe", b"", b"goal"])
def test_bad_json_is_rejected(payload):
    with pytest.raises(MessageError):
        strict_loads(payload)


def test_state_decodes_to_the_planning_pose(schemas):
    msg = schemas.decode("robot_state", json.dumps(state(1.5, -0.5, 3.1, -3.1)))
    pose = pose_from_state(msg)
    assert (pose.x, pose.y) == (1.5, -0.5)
    assert abs(pose.yaw) == pytest.approx(math.pi)


@pytest.mark.parametrize(
    "mutate",
    [
        lambda m: m.pop("com"),
        lambda m: m["com"].pop("x"),
        lambda m: m["com"].update(x="1.0"),
        lambda m: m.update(support="both"),
        lambda m: m["header"].update(seq=-1),
        lambda m: m.update(extra=1),
    ],
)
def test_malformed_states_are_rejected(schemas, mutate):
    msg = state()
    mutate(msg)
    with pytest.raises(MessageError, match="robot_state schema"):
        schemas.decode("robot_state", json.dumps(msg))


def test_goal_round_trip_and_frame_check(schemas):
    headers = Headers()
    msg = goal_message(Pose(4.0, 0.5, 0.3), headers.next("goal"))
    decoded = schemas.decode("goal", schemas.encode("goal", msg))
    assert goal_from_message(decoded) == Pose(4.0, 0.5, 0.3)
    msg["header"]["frame"] = "base"
    with pytest.raises(MessageError, match="frame 'base'"):
        goal_from_message(schemas.decode("goal", json.dumps(msg)))


def test_headers_count_per_topic():
    headers = Headers(clock=lambda: 12.5)
    assert [headers.next("goal")["seq"] for _ in range(3)] == [0, 1, 2]
    assert headers.next("plan/waypoints") == {"stamp": 12.5, "frame": "world", "seq": 0}


def test_obstacle_map_round_trip(schemas):
    obstacles = Obstacles((Circle(1.0, 2.0, 0.3),), (Polygon(((0.0, 0.0), (1.0, 0.0), (0.5, 1.0))),))
    data = schemas.encode("obstacle_map", obstacle_map_message(obstacles, Headers().next("map/obstacles")))
    assert obstacles_from_message(schemas.decode("obstacle_map", data)) == obstacles


def test_non_convex_polygon_in_a_map_message_is_rejected(schemas):
    msg = obstacle_map_message(Obstacles(), Headers().next("map/obstacles"))
    msg["polygons"] = [{"points": [{"x": 0, "y": 0}, {"x": 2, "y": 0}, {"x": 1, "y": 0.5}, {"x": 2, "y": 1}, {"x": 0, "y": 1}]}]
    with pytest.raises(MessageError, match="not convex"):
        obstacles_from_message(schemas.decode("obstacle_map", json.dumps(msg)))


def test_waypoints_message_validates(schemas, default_map):
    plan = Planner(default_map.bounds, default_map.obstacles, PlannerConfig(seed=1)).plan(default_map.start, default_map.goal)
    msg = waypoints_message(default_map.goal, plan, Headers().next("plan/waypoints"))
    decoded = schemas.decode("waypoints", schemas.encode("waypoints", msg))
    assert len(decoded["waypoints"]) == len(plan.waypoints)
    assert decoded["goal"] == {"x": 4.0, "y": 0.5, "yaw": 0.0}
    empty = waypoints_message(default_map.goal, None, Headers().next("plan/waypoints"))
    assert schemas.decode("waypoints", schemas.encode("waypoints", empty))["waypoints"] == []


def test_encode_refuses_invalid_messages(schemas):
    with pytest.raises(MessageError):
        schemas.encode("goal", {"header": Headers().next("goal"), "x": 1.0, "y": 2.0})
    with pytest.raises(MessageError, match="non-finite"):
        schemas.encode("goal", goal_message(Pose(math.nan, 0.0, 0.0), Headers().next("goal")))


def _mutations(message, rng, n):
    """Random structural and type mutations of a valid message."""
    import copy

    replacements = [None, True, "x", -1, 0, 1.5, -0.5, [], {}, [1, 2], 2**60]

    def paths(node, prefix=()):
        yield prefix
        if isinstance(node, dict):
            for k, v in node.items():
                yield from paths(v, prefix + (k,))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                yield from paths(v, prefix + (i,))

    all_paths = [p for p in paths(message) if p]
    for _ in range(n):
        m = copy.deepcopy(message)
        path = rng.choice(all_paths)
        parent = m
        for key in path[:-1]:
            parent = parent[key]
        action = rng.random()
        if action < 0.3 and isinstance(parent, dict):
            del parent[path[-1]]
        elif action < 0.4 and isinstance(parent, dict):
            parent["extra"] = 1
        else:
            parent[path[-1]] = rng.choice(replacements)
        yield m


def test_inlined_schemas_agree_with_the_files(schemas, default_map):
    import random

    import jsonschema

    plan = Planner(default_map.bounds, default_map.obstacles, PlannerConfig(seed=1)).plan(default_map.start, default_map.goal)
    h = Headers()
    valid = {
        "robot_state": state(),
        "goal": goal_message(Pose(1.0, 2.0, 0.5), h.next("goal")),
        "waypoints": waypoints_message(default_map.goal, plan, h.next("plan/waypoints")),
        "obstacle_map": obstacle_map_message(
            Obstacles(default_map.obstacles.circles, (Polygon(((0.0, 0.0), (1.0, 0.0), (0.5, 1.0))),)), h.next("map/obstacles")
        ),
    }
    rng = random.Random(11)
    for name, message in valid.items():
        original = json.loads((SCHEMA_DIR / f"{name}.schema.json").read_text())
        reference = jsonschema.validators.validator_for(original)(original)
        assert reference.is_valid(message)
        disagreements = rejected = 0
        for m in _mutations(message, rng, 300):
            expected = reference.is_valid(m)
            rejected += not expected
            try:
                schemas.validate(name, m)
                got = True
            except MessageError:
                got = False
            disagreements += got != expected
        assert disagreements == 0, name
        assert rejected > 100, name
