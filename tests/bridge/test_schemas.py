"""The Footfall message schemas in config/schemas/ are well-formed and strict.

Every schema is valid JSON Schema draft 2020-12, every object in it forbids extra fields and
requires all of its properties, every message has the common header, and a payload of each
topic as a Python node would write it validates while broken ones do not.
"""
import json
import pathlib

import pytest
from jsonschema import Draft202012Validator

SCHEMAS = pathlib.Path(__file__).resolve().parents[2] / "config" / "schemas"
NAMES = [
    "velocity_command", "goal", "waypoints", "obstacle_map", "robot_state",
    "footstep_plan", "trajectory", "diagnostics", "clock", "push",
    "joints", "measured_state",
]


def load(name):
    return json.loads((SCHEMAS / f"{name}.schema.json").read_text())


def objects(node):
    """Every sub-schema of type object."""
    if isinstance(node, dict):
        if node.get("type") == "object":
            yield node
        for v in node.values():
            yield from objects(v)
    elif isinstance(node, list):
        for v in node:
            yield from objects(v)


def test_one_schema_file_per_topic():
    assert sorted(p.name.removesuffix(".schema.json") for p in SCHEMAS.glob("*.schema.json")) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_schema_is_strict_draft_2020_12(name):
    schema = load(name)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    Draft202012Validator.check_schema(schema)
    assert schema["$id"] == f"footfall/{name}"
    for obj in objects(schema):
        assert obj["additionalProperties"] is False
        assert sorted(obj["required"]) == sorted(obj["properties"])
    assert schema["properties"]["header"] == {"$ref": "#/$defs/header"}
    assert schema["$defs"]["header"]["required"] == ["stamp", "frame", "seq"]


HEADER = {"stamp": 1712.25, "frame": "world", "seq": 3}
FOOT = {"x": 0.0, "y": 0.1, "z": 0.0, "yaw": 0.0}
VALID = {
    "velocity_command": {"header": dict(HEADER, frame="base"), "vx": 0.2, "vy": 0.0, "wz": -0.1},
    "goal": {"header": HEADER, "x": 3, "y": -1, "yaw": 1.57},
    "waypoints": {"header": HEADER, "goal": {"x": 3, "y": -1, "yaw": 0}, "waypoints": [{"x": 0, "y": 0, "yaw": 0}]},
    "obstacle_map": {"header": HEADER, "circles": [{"x": 1, "y": 1, "radius": 0.2}],
                     "polygons": [{"points": [[0, 0], [1, 0], [1, 1], [0, 1]]}]},
    "robot_state": {"header": HEADER, "t": 0.005,
                    "com": {"x": 0, "y": 0, "z": 0.8, "vx": 0, "vy": 0, "ax": 0, "ay": 0},
                    "cop": {"x": 0, "y": 0}, "left_foot": FOOT, "right_foot": dict(FOOT, y=-0.1),
                    "support": "double", "mode": "standing"},
    "footstep_plan": {"header": HEADER, "iteration": 7, "status": "fallback_shifted",
                      "support_foot": {"side": "left", "x": 0, "y": 0.1, "yaw": 0},
                      "steps": [{"side": "right", "x": 0.2, "y": -0.1, "yaw": 0, "t_land": 0.8}]},
    "trajectory": {"header": HEADER, "samples": [
        {"t": 0.0, "com": {"x": 0, "y": 0, "z": 0.8}, "cop": {"x": 0, "y": 0}, "left_foot": FOOT, "right_foot": FOOT}]},
    "diagnostics": {"header": HEADER, "iterations": 10, "solver": "clarabel", "solve_us_median": 900.0,
                    "solve_us_p99": 2000.0, "qp_failures": 0, "fallbacks": 1, "deadline_misses": 0,
                    "rejected_messages": 0, "last_fallback_reason": None, "mode": "walking",
                    "fell_at": None, "fall_reason": None},
    "clock": {"header": HEADER, "t": 12.0},
    "push": {"header": HEADER, "fx": 0.0, "fy": -120.5, "duration": 0.1},
    "joints": {"header": HEADER, "t": 0.5,
               "base": {"x": 0, "y": 0, "z": 0.65, "qx": 0, "qy": 0, "qz": 0, "qw": 1,
                        "vx": 0.2, "vy": 0, "vz": 0, "wx": 0, "wy": 0, "wz": 0},
               "joints": [{"name": "RLEG_JOINT0", "q": 0.01, "qdot": -0.2}]},
    "measured_state": {"header": HEADER, "t": 0.5,
                       "base": {"x": 0, "y": 0, "z": 0.65, "qx": 0, "qy": 0, "qz": 0, "qw": 1,
                                "vx": 0.2, "vy": 0, "vz": 0, "wx": 0, "wy": 0, "wz": 0},
                       "com": {"x": 0, "y": 0, "z": 0.8, "vx": 0.2, "vy": 0, "vz": 0},
                       "cop": {"x": 0, "y": 0.09, "valid": True},
                       "contacts": {"left": {"in_contact": True, "force": 560.0},
                                    "right": {"in_contact": False, "force": 0.0}},
                       "joints": [{"name": "RLEG_JOINT0", "q": 0.01, "qdot": -0.2}], "fallen": False},
}

INVALID = [
    ("clock", {"header": HEADER}),
    ("clock", {"header": HEADER, "t": 1, "extra": 1}),
    ("clock", {"header": dict(HEADER, seq=-1), "t": 1}),
    ("clock", {"header": dict(HEADER, seq=1.5), "t": 1}),
    ("clock", {"header": dict(HEADER, frame=""), "t": 1}),
    ("obstacle_map", {"header": HEADER, "circles": [{"x": 1, "y": 1, "radius": 0}], "polygons": []}),
    ("obstacle_map", {"header": HEADER, "circles": [], "polygons": [{"points": [[0, 0], [1, 0]]}]}),
    ("obstacle_map", {"header": HEADER, "circles": [], "polygons": [{"points": [[0, 0, 0], [1, 0], [0, 1]]}]}),
    ("robot_state", dict(VALID["robot_state"], support="both")),
    ("footstep_plan", dict(VALID["footstep_plan"], steps=[{"side": "middle", "x": 0, "y": 0, "yaw": 0, "t_land": 0}])),
    ("diagnostics", {k: v for k, v in VALID["diagnostics"].items() if k != "last_fallback_reason"}),
    ("diagnostics", dict(VALID["diagnostics"], solve_us_p99=-1)),
    ("push", dict(VALID["push"], duration=0)),
    ("push", {k: v for k, v in VALID["push"].items() if k != "fy"}),
    ("joints", dict(VALID["joints"], joints=[{"name": "", "q": 0, "qdot": 0}])),
    ("joints", dict(VALID["joints"], base={"x": 0})),
    ("measured_state", dict(VALID["measured_state"], fallen="no")),
]


@pytest.mark.parametrize("name", NAMES)
def test_valid_payload(name):
    Draft202012Validator(load(name)).validate(json.loads(json.dumps(VALID[name])))


@pytest.mark.parametrize("name,payload", INVALID)
def test_invalid_payload(name, payload):
    assert not Draft202012Validator(load(name)).is_valid(payload)
