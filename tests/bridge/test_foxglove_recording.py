"""The recordings of a real walk on a small map and of the demo (controller, planner,
``bridge record``; conftest.py), read back with Python ``mcap``: every Foxglove channel's messages, decoded from protobuf with the schema in
the file, validate against Foxglove's published JSON Schemas (``@foxglove/schemas``), and the
scene says what the raw messages say: footprints where the plans put them, obstacles and their
margin, transforms onto the feet, the planner's path, logs of the mode changes. Every raw
channel's messages validate against their own schema, which Foxglove's parser accepts.
"""
from __future__ import annotations

import json
import math
import re
from collections import defaultdict

import pytest
from jsonschema import Draft202012Validator
from mcap.reader import make_reader

from foxglove_jsonschema import fits, parse_json_schema
from foxglove_messages import Decoder, published_schemas

ROBOT = "hrp2"
SCENE = {
    f"/footfall/{ROBOT}/scene/footsteps": "foxglove.SceneUpdate",
    f"/footfall/{ROBOT}/scene/obstacles": "foxglove.SceneUpdate",
    f"/footfall/{ROBOT}/scene/com": "foxglove.SceneUpdate",
    f"/footfall/{ROBOT}/tf": "foxglove.FrameTransforms",
    f"/footfall/{ROBOT}/log": "foxglove.Log",
    f"/footfall/{ROBOT}/path": "foxglove.PosesInFrame",
}
MARGIN = 0.4  # config/hrp2.toml [obstacles] security_margin
FOOT = (0.2172, 0.138)  # [robot] foot_length, foot_width


@pytest.fixture(scope="module", params=["walk", "demo"])
def source(request):
    """The walk on the small map, or the demo on the default map."""
    return request.getfixturevalue(request.param)


@pytest.fixture(scope="module")
def recording(source):
    """``(channels, raw, fox)``: channel info by topic, raw messages ``[(topic, log_time, dict)]``,
    Foxglove messages ``[(topic, log_time, JSON form)]``."""
    walk = source
    assert walk.reached_goal, f"the walk did not reach the goal; logs in {walk.log_dir}"
    channels, raw, fox, decoders = {}, [], [], {}
    with open(walk.mcap, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None, "the recorder finished the file"
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            channels.setdefault(channel.topic, (schema.name, schema.encoding, channel.message_encoding, schema.data))
            if schema.encoding == "protobuf":
                dec = decoders.setdefault(schema.id, Decoder(schema.data))
                fox.append((channel.topic, message.log_time, dec.to_json(schema.name, message.data)))
            else:
                raw.append((channel.topic, message.log_time, json.loads(message.data)))
    return channels, raw, fox


def yaw(q: dict) -> float:
    return 2.0 * math.atan2(q["z"], q["w"])


def test_every_scene_channel_is_there_with_its_well_known_schema(recording):
    channels, _, fox = recording
    for topic, name in SCENE.items():
        assert topic in channels, (topic, sorted(channels))
        assert channels[topic][:3] == (name, "protobuf", "protobuf"), channels[topic][:3]
        assert any(t == topic for t, _, _ in fox), f"no message on {topic}"


def test_foxglove_messages_validate_against_the_published_schemas(recording):
    _, _, fox = recording
    schemas = published_schemas()
    validators = {name: Draft202012Validator(schemas[name]) for name in set(SCENE.values())}
    counts = defaultdict(int)
    for topic, _, msg in fox:
        errors = [f"{list(e.path)}: {e.message}" for e in validators[SCENE[topic]].iter_errors(msg)]
        assert not errors, (topic, errors[:5])
        counts[topic] += 1
    print("validated", dict(counts))
    assert sum(counts.values()) > 100


def test_published_schemas_are_the_real_ones():
    """All of them, and the parser's port reads every one (as Foxglove's own test does); they
    reject a broken message."""
    schemas = published_schemas()
    assert len(schemas) >= 45 and set(SCENE.values()) <= set(schemas)
    for name, schema in schemas.items():
        parse_json_schema(schema, name)
    v = Draft202012Validator(schemas["foxglove.Log"])
    assert not v.is_valid({"timestamp": {"sec": 1, "nsec": 0}, "level": 2, "message": "m", "name": "n", "file": "f"})
    assert not v.is_valid({"timestamp": {"sec": 1, "nsec": 2e9}, "level": 2, "message": "m", "name": "n", "file": "f", "line": 0})


def test_raw_messages_validate_and_their_schemas_parse_in_foxglove(recording):
    channels, raw, _ = recording
    validators = {}
    for topic, (name, encoding, msg_encoding, data) in channels.items():
        if encoding != "jsonschema":
            continue
        schema = json.loads(data)
        parse_json_schema(schema, name)
        validators[topic] = (Draft202012Validator(schema), parse_json_schema(schema, name), name)
    for topic, _, msg in raw:
        v, datatypes, name = validators[topic]
        errors = [e.message for e in v.iter_errors(msg)]
        assert not errors, (topic, errors[:3], msg)
        assert fits(msg, datatypes, name) == [], topic
    seen = {t.rsplit(f"{ROBOT}/", 1)[1] for t, _, _ in raw}
    assert {"state", "plan/footsteps", "trajectory", "diagnostics", "map/obstacles", "plan/waypoints"} <= seen, seen


def by_time(messages, topic):
    out = defaultdict(list)
    for t, lt, m in messages:
        if t == topic:
            out[lt].append(m)
    return out


def test_planned_footprints_are_the_plans(recording):
    _, raw, fox = recording
    plans = by_time(raw, f"footfall/{ROBOT}/plan/footsteps")
    n = 0
    for topic, lt, msg in fox:
        if topic != f"/footfall/{ROBOT}/scene/footsteps":
            continue
        planned = next(e for e in msg["entities"] if e["id"] == "planned")
        meta = {kv["key"]: kv["value"] for kv in planned["metadata"]}
        (plan,) = [p for p in plans[lt] if str(p["iteration"]) == meta["iteration"]]
        assert len(planned["cubes"]) == len(plan["steps"])
        for cube, step in zip(planned["cubes"], plan["steps"]):
            p = cube["pose"]["position"]
            assert (p["x"], p["y"]) == (step["x"], step["y"])
            assert abs(yaw(cube["pose"]["orientation"]) - step["yaw"]) < 1e-9
            assert (cube["size"]["x"], cube["size"]["y"]) == FOOT
            left = cube["color"]["b"] > cube["color"]["r"]
            assert left == (step["side"] == "left")
        n += 1
    assert n > 20, f"{n} footstep scenes"


def test_landed_footprints_are_the_support_feet(recording, source):
    """The two feet of the initial stance, then every new support foot of the plans, in order."""
    _, raw, fox = recording
    landed_expected = []

    def land(f):
        last = [s for s in landed_expected if s["side"] == f["side"]]
        if not last or not _same(last[-1], f):
            landed_expected.append(f)

    for t, _, m in raw:
        if t == f"footfall/{ROBOT}/state" and not landed_expected:
            land(dict(m["left_foot"], side="left"))
            land(dict(m["right_foot"], side="right"))
        elif t == f"footfall/{ROBOT}/plan/footsteps":
            land(m["support_foot"])
    last = [m for t, _, m in fox if t == f"/footfall/{ROBOT}/scene/footsteps"][-1]
    landed = next(e for e in last["entities"] if e["id"] == "landed")["cubes"]
    positions = [(c["pose"]["position"]["x"], c["pose"]["position"]["y"]) for c in landed]
    assert len(landed_expected) >= 6, landed_expected
    assert positions == [(s["x"], s["y"]) for s in landed_expected]
    gx, gy = source.goal
    assert min(math.hypot(x - gx, y - gy) for x, y in positions) < 0.3, "footprints reach the goal"


def _same(a, b):
    return math.hypot(a["x"] - b["x"], a["y"] - b["y"]) < 1e-3 and abs(a["yaw"] - b["yaw"]) < 1e-2


def test_obstacles_and_their_margin_are_the_map(recording):
    _, raw, fox = recording
    maps = by_time(raw, f"footfall/{ROBOT}/map/obstacles")
    n = 0
    for topic, lt, msg in fox:
        if topic != f"/footfall/{ROBOT}/scene/obstacles":
            continue
        solid = next(e for e in msg["entities"] if e["id"] == "obstacles")
        margins = next(e for e in msg["entities"] if e["id"] == "margins")
        seq = {kv["key"]: kv["value"] for kv in solid["metadata"]}["seq"]
        (m,) = [m for m in maps[lt] if str(m["header"]["seq"]) == seq]
        assert len(solid["cylinders"]) == len(margins["cylinders"]) == len(m["circles"]) >= 1
        for cyl, margin, c in zip(solid["cylinders"], margins["cylinders"], m["circles"]):
            assert (cyl["pose"]["position"]["x"], cyl["pose"]["position"]["y"]) == (c["x"], c["y"])
            assert cyl["size"]["x"] == 2 * c["radius"]
            assert abs(margin["size"]["x"] - 2 * (c["radius"] + MARGIN)) < 1e-12
            assert margin["color"]["a"] < 0.5
        loops = [[(p["x"], p["y"]) for p in line["points"]] for line in solid["lines"]]
        # Each polygon twice: at the floor and at the obstacles' height.
        assert loops == [[(q["x"], q["y"]) for q in poly["points"]] for poly in m["polygons"] for _ in range(2)]
        n += 1
    assert n >= 3


def test_transforms_put_the_feet_where_the_state_has_them(recording):
    _, raw, fox = recording
    states = by_time(raw, f"footfall/{ROBOT}/state")
    n = 0
    for topic, lt, msg in fox:
        if topic != f"/footfall/{ROBOT}/tf":
            continue
        (s,) = states[lt]
        tf = {t["child_frame_id"]: t for t in msg["transforms"]}
        base = tf["base"]
        assert base["parent_frame_id"] == "world"
        bx, by, bz = (base["translation"][k] for k in "xyz")
        assert (bx, by, bz) == (s["com"]["x"], s["com"]["y"], s["com"]["z"])
        by_ = yaw(base["rotation"])
        for frame, foot in (("left_foot", s["left_foot"]), ("right_foot", s["right_foot"])):
            t = tf[frame]
            assert t["parent_frame_id"] == "base"
            dx, dy, dz = (t["translation"][k] for k in "xyz")
            x = bx + math.cos(by_) * dx - math.sin(by_) * dy
            y = by + math.sin(by_) * dx + math.cos(by_) * dy
            assert abs(x - foot["x"]) < 1e-9 and abs(y - foot["y"]) < 1e-9 and abs(bz + dz - foot["z"]) < 1e-9
            d = by_ + yaw(t["rotation"]) - foot["yaw"]
            assert abs(math.atan2(math.sin(d), math.cos(d))) < 1e-9
        n += 1
    assert n == sum(len(v) for v in states.values()), "one FrameTransforms per state"


def test_path_is_the_planners_waypoints(recording):
    _, raw, fox = recording
    wps = by_time(raw, f"footfall/{ROBOT}/plan/waypoints")
    paths = [(lt, m) for t, lt, m in fox if t == f"/footfall/{ROBOT}/path"]
    assert paths
    for lt, p in paths:
        (w,) = wps[lt]
        assert p["frame_id"] == "world"
        assert [(q["position"]["x"], q["position"]["y"]) for q in p["poses"]] == [(a["x"], a["y"]) for a in w["waypoints"]]


def test_logs_tell_the_mode_changes(recording):
    _, raw, fox = recording
    logs = [m["message"] for t, _, m in fox if t == f"/footfall/{ROBOT}/log"]
    modes = []
    for t, _, m in raw:
        if t == f"footfall/{ROBOT}/state" and (not modes or modes[-1] != m["mode"]):
            modes.append(m["mode"])
    changes = [f"mode {a} -> {b}" for a, b in zip(modes, modes[1:])]
    assert len(changes) >= 2, modes
    logged = [line.split(" at t")[0] for line in logs if line.startswith("mode ") and "->" in line]
    assert logged == changes, (logged, changes)


def test_com_scene_follows_the_state(recording):
    _, raw, fox = recording
    states = [m for t, _, m in raw if t == f"footfall/{ROBOT}/state"]
    coms = [m for t, _, m in fox if t == f"/footfall/{ROBOT}/scene/com"]
    duration = states[-1]["t"] - states[0]["t"]
    assert abs(len(coms) - duration / 0.1) <= 3, (len(coms), duration)
    paths = [e for m in coms for e in m["entities"] if e["id"] == "com_path"]
    last = paths[-1]["lines"][0]["points"]
    assert math.hypot(last[0]["x"] - states[0]["com"]["x"], last[0]["y"] - states[0]["com"]["y"]) < 0.05
    support = [e for m in coms for e in m["entities"] if e["id"] == "support"]
    assert all(3 <= len(e["lines"][0]["points"]) <= 8 for e in support)


def test_logged_counters_add_up_and_are_rate_limited(recording):
    """Each counter log says what the counter gained since the last one: the gains add up to the
    running total it names, never beyond the controller's count, at most once a second."""
    _, raw, fox = recording
    diags = [m for t, _, m in raw if t == f"footfall/{ROBOT}/diagnostics"]
    logs = [m["message"] for t, _, m in fox if t == f"/footfall/{ROBOT}/log"]
    counters = [m for m in map(COUNTER.match, logs) if m]
    assert len(counters) == len([line for line in logs if not line.startswith(("mode ", "fell at"))])
    for what, key in COUNTERS.items():
        total = 0
        for m in (m for m in counters if m["what"] == what):
            total += int(m["gain"])
            assert total == int(m["total"]), (what, m.string)
        assert total <= diags[-1][key], (what, total, diags[-1][key])
    duration = diags[-1]["header"]["stamp"] - diags[0]["header"]["stamp"]
    assert len(counters) <= len(COUNTERS) * (duration + 1), (len(counters), duration)


COUNTER = re.compile(r"^(?P<gain>\d+) (?P<what>.+?) \((?P<total>\d+) in all\)")
COUNTERS = {"fallback(s)": "fallbacks", "QP failure(s)": "qp_failures", "deadline miss(es)": "deadline_misses",
            "rejected message(s)": "rejected_messages"}
