"""The Footfall message schemas in config/schemas/ are well-formed and strict.

Every schema is valid JSON Schema draft 2020-12, every object in it forbids extra fields and
requires all of its properties (but the few optional ones), every message has the common header,
and a payload of each topic as a Python node would write it validates while broken ones do not.
Every schema is in the subset Foxglove's JSON-schema parser accepts (``foxglove_jsonschema``, a
port of its rules), and the valid payloads fit the datatypes it builds.
"""
import json
import pathlib

import pytest
from jsonschema import Draft202012Validator

from foxglove_jsonschema import UnsupportedSchema, fits, parse_json_schema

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
        optional = OPTIONAL.get(name, []) if obj is schema else []
        assert sorted(obj["required"] + optional) == sorted(obj["properties"])
    assert schema["properties"]["header"] == load("clock")["properties"]["header"]
    assert schema["properties"]["header"]["required"] == ["stamp", "frame", "seq"]


# Fields omitted while they have no value (Foxglove's parser has no null type), and fields a robot
# may leave out (docs/topics.md, `measured`).
OPTIONAL = {"diagnostics": ["last_fallback_reason", "fell_at", "fall_reason"], "measured_state": ["soles", "halted"]}


@pytest.mark.parametrize("name", NAMES)
def test_foxglove_parses_the_schema(name):
    datatypes = parse_json_schema(load(name), f"footfall.{name}")
    assert [f["name"] for f in datatypes[f"footfall.{name}"]] == list(load(name)["properties"])
    assert {f["name"]: f["type"] for f in datatypes[f"footfall.{name}.header"]} == {
        "stamp": "float64", "frame": "string", "seq": "uint32"}
    assert fits(VALID[name], datatypes, f"footfall.{name}") == []


def test_foxglove_sees_polygon_points_as_objects():
    datatypes = parse_json_schema(load("obstacle_map"), "m")
    assert {"name": "points", "type": "m.polygons.points", "isComplex": True, "isArray": True} in datatypes["m.polygons"]
    assert [f["name"] for f in datatypes["m.polygons.points"]] == ["x", "y"]


OBJ = {"type": "object"}
REJECTED = [
    ({"type": "object", "properties": {"h": {"$ref": "#/$defs/header"}}, "$defs": {"header": OBJ}}, "Unsupported type undefined for h"),
    ({"type": "object", "properties": {"r": {"type": ["string", "null"]}}}, 'Unsupported type ["string", "null"] for r'),
    ({"type": "object", "properties": {"r": {"type": "null"}}}, 'Unsupported type "null" for r'),
    ({"type": "object", "properties": {"s": {"enum": ["left", "right"]}}}, "Unsupported type undefined for s"),
    ({"type": "object", "properties": {"s": {"oneOf": [{"const": "left"}, {"const": "right"}]}}}, "oneOf alternatives must have number values"),
    ({"type": "object", "properties": {"p": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}}}, 'Unsupported type "array" for array item p'),
    ({"type": "object", "properties": {"p": {"type": "array", "prefixItems": [{"type": "number"}], "items": False}}}, "Unsupported type undefined for array item p"),
    ({"type": "object", "properties": {"b": {"type": "string", "contentEncoding": "hex"}}}, 'Unsupported contentEncoding "hex" in b'),
    ({"type": "object", "properties": {"o": {"type": "object", "properties": {"x": {}}}}}, "Unsupported type undefined for o.x"),
    ({"properties": {}}, 'Expected "type": "object" for schema X, got undefined'),
    ({"type": "string"}, 'Expected "type": "object" for schema X, got "string"'),
]


@pytest.mark.parametrize("schema,message", REJECTED)
def test_foxglove_parser_rules_reject(schema, message):
    with pytest.raises(UnsupportedSchema) as e:
        parse_json_schema(schema, "X")
    assert message in str(e.value)


def test_foxglove_parser_rules_accept():
    schema = {"type": "object", "properties": {
        "e": {"oneOf": [{"title": "A", "const": 0}, {"title": "B", "const": 1}]},
        "b": {"type": "string", "contentEncoding": "base64"}, "n": {"type": "integer"},
        "u": {"type": "integer", "minimum": 0}, "a": {"type": "array", "items": {"type": "object", "properties": {"x": {"type": "number"}}}}}}
    d = parse_json_schema(schema, "X")
    assert [(f["name"], f["type"]) for f in d["X"]] == [("A", "uint32"), ("B", "uint32"), ("e", "uint32"), ("b", "uint8"), ("n", "int32"), ("u", "uint32"), ("a", "X.a")]
    assert fits({"a": [{"x": 1}], "u": 3}, d, "X") == []
    assert fits({"a": [{"x": "1"}], "z": 0}, d, "X") == ["$.a[0].x: '1' is not a float64", "$.z: not in the schema"]


HEADER = {"stamp": 1712.25, "frame": "world", "seq": 3}
FOOT = {"x": 0.0, "y": 0.1, "z": 0.0, "yaw": 0.0}
VALID = {
    "velocity_command": {"header": dict(HEADER, frame="base"), "vx": 0.2, "vy": 0.0, "wz": -0.1},
    "goal": {"header": HEADER, "x": 3, "y": -1, "yaw": 1.57},
    "waypoints": {"header": HEADER, "goal": {"x": 3, "y": -1, "yaw": 0}, "waypoints": [{"x": 0, "y": 0, "yaw": 0}]},
    "obstacle_map": {"header": HEADER, "circles": [{"x": 1, "y": 1, "radius": 0.2}],
                     "polygons": [{"points": [{"x": 0, "y": 0}, {"x": 1, "y": 0}, {"x": 1, "y": 1}, {"x": 0, "y": 1}]}]},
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
                    "rejected_messages": 0, "last_fallback_reason": "qp_failed", "mode": "walking",
                    "fell_at": 3.25, "fall_reason": "not_capturable"},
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
                       "joints": [{"name": "RLEG_JOINT0", "q": 0.01, "qdot": -0.2}], "fallen": False,
                       "soles": {"left": {"x": 0, "y": 0.1, "z": 0, "yaw": 0},
                                 "right": {"x": 0.2, "y": -0.1, "z": 0.03, "yaw": 0.1}},
                       "halted": False},
}

INVALID = [
    ("clock", {"header": HEADER}),
    ("clock", {"header": HEADER, "t": 1, "extra": 1}),
    ("clock", {"header": dict(HEADER, seq=-1), "t": 1}),
    ("clock", {"header": dict(HEADER, seq=1.5), "t": 1}),
    ("clock", {"header": dict(HEADER, frame=""), "t": 1}),
    ("obstacle_map", {"header": HEADER, "circles": [{"x": 1, "y": 1, "radius": 0}], "polygons": []}),
    ("obstacle_map", {"header": HEADER, "circles": [], "polygons": [{"points": [{"x": 0, "y": 0}, {"x": 1, "y": 0}]}]}),
    ("obstacle_map", {"header": HEADER, "circles": [], "polygons": [{"points": [{"x": 0, "y": 0, "z": 0}, {"x": 1, "y": 0}, {"x": 0, "y": 1}]}]}),
    ("obstacle_map", {"header": HEADER, "circles": [], "polygons": [{"points": [[0, 0], [1, 0], [0, 1]]}]}),
    ("robot_state", dict(VALID["robot_state"], support="both")),
    ("footstep_plan", dict(VALID["footstep_plan"], steps=[{"side": "middle", "x": 0, "y": 0, "yaw": 0, "t_land": 0}])),
    ("diagnostics", {k: v for k, v in VALID["diagnostics"].items() if k != "mode"}),
    ("diagnostics", dict(VALID["diagnostics"], fell_at=None)),
    ("diagnostics", dict(VALID["diagnostics"], last_fallback_reason=None)),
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


def test_optional_fields_may_be_omitted():
    absent = {k: v for k, v in VALID["diagnostics"].items() if k not in OPTIONAL["diagnostics"]}
    Draft202012Validator(load("diagnostics")).validate(absent)


@pytest.mark.parametrize("name,payload", INVALID)
def test_invalid_payload(name, payload):
    assert not Draft202012Validator(load(name)).is_valid(payload)
