"""JSON messages: schema loading, strict decoding and validation, conversions. No Zenoh here.

Schemas are the files ``config/schemas/<name>.schema.json`` of the repository (the single definition
of every message); they are loaded at run time.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import jsonschema

from footfall_planner.geometry import Obstacles, Pose, mean_angle
from footfall_planner.maps import MapError, parse_obstacles
from footfall_planner.planning import Plan

SCHEMA_ENV = "FOOTFALL_SCHEMA_DIR"

TOPIC_SCHEMAS = {
    "state": "robot_state",
    "goal": "goal",
    "plan/waypoints": "waypoints",
    "map/obstacles": "obstacle_map",
}

WORLD = "world"


class MessageError(ValueError):
    """A message that is not valid JSON or does not match its schema."""


def find_schema_dir(start: str | Path | None = None) -> Path:
    """Locate ``config/schemas``: ``$FOOTFALL_SCHEMA_DIR``, else the nearest one above ``start``,
    this package or the working directory."""
    env = os.environ.get(SCHEMA_ENV)
    if env:
        return Path(env)
    roots = [Path(start)] if start is not None else []
    roots += [Path(__file__).resolve().parent, Path.cwd()]
    for root in roots:
        for d in (root, *root.parents):
            candidate = d / "config" / "schemas"
            if (candidate / "goal.schema.json").is_file():
                return candidate
    raise FileNotFoundError(f"no config/schemas directory found (set {SCHEMA_ENV} or pass --schemas)")


def _reject_constant(name: str):
    raise MessageError(f"non-finite number {name} is not allowed")


def _check_finite(value, path: str = "$") -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise MessageError(f"{path}: non-finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{path}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{path}[{i}]")


def strict_loads(payload: bytes | str):
    """Parse JSON, refusing NaN, Infinity and numbers that overflow to infinity."""
    try:
        text = payload.decode("utf-8") if isinstance(payload, (bytes, bytearray)) else payload
        value = json.loads(text, parse_constant=_reject_constant)
    except UnicodeDecodeError as e:
        raise MessageError(f"payload is not UTF-8: {e}") from e
    except json.JSONDecodeError as e:
        raise MessageError(f"invalid JSON: {e}") from e
    _check_finite(value)
    return value


def inline_refs(schema: dict) -> dict:
    """The schema with every plain local ``{"$ref": "#/$defs/NAME"}`` replaced by its definition.

    Same meaning, about twice as fast to validate with ``jsonschema`` (states arrive every 5 ms).
    Other references are kept, and so is ``$defs``, so they still resolve.
    """
    defs = schema.get("$defs", {})

    def walk(node, depth=0):
        if isinstance(node, dict):
            ref = node.get("$ref")
            if len(node) == 1 and isinstance(ref, str) and ref.startswith("#/$defs/") and depth < 32:
                name = ref[len("#/$defs/"):]
                if name in defs and "/" not in name:
                    return walk(defs[name], depth + 1)
            return {k: walk(v, depth) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v, depth) for v in node]
        return node

    return walk(schema)


class SchemaSet:
    """Validators for the message schemas in one directory."""

    def __init__(self, directory: str | Path | None = None, names=None):
        self.directory = Path(directory) if directory is not None else find_schema_dir()
        self._validators = {}
        for name in names or sorted(set(TOPIC_SCHEMAS.values())):
            path = self.directory / f"{name}.schema.json"
            try:
                schema = json.loads(path.read_text())
            except FileNotFoundError as e:
                raise FileNotFoundError(f"schema file {path} is missing") from e
            cls = jsonschema.validators.validator_for(schema)
            cls.check_schema(schema)
            self._validators[name] = cls(inline_refs(schema))

    def validate(self, name: str, message) -> None:
        """Raise :class:`MessageError` if ``message`` does not match schema ``name``."""
        _check_finite(message)
        self._check(name, message)

    def _check(self, name: str, message) -> None:
        validator = self._validators[name]
        if validator.is_valid(message):
            return
        error = jsonschema.exceptions.best_match(validator.iter_errors(message))
        if error is not None:
            where = "/".join(str(p) for p in error.absolute_path) or "(root)"
            raise MessageError(f"{name} schema: at {where}: {error.message}")

    def decode(self, name: str, payload: bytes | str) -> dict:
        """Parse and validate a payload against schema ``name``."""
        message = strict_loads(payload)
        self._check(name, message)
        return message

    def encode(self, name: str, message: dict) -> bytes:
        """Validate ``message`` against schema ``name`` and serialise it."""
        self.validate(name, message)
        return json.dumps(message, allow_nan=False, separators=(",", ":")).encode()


class Headers:
    """Builds message headers with a per-topic sequence number."""

    def __init__(self, frame: str = WORLD, clock=time.time):
        self.frame = frame
        self._clock = clock
        self._seq: dict[str, int] = {}

    def next(self, topic: str) -> dict:
        """The header for the next message on ``topic``."""
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        return {"stamp": max(0.0, float(self._clock())), "frame": self.frame, "seq": seq}


def _require_world(message: dict) -> None:
    frame = message["header"]["frame"]
    if frame != WORLD:
        raise MessageError(f"frame {frame!r} is not supported, expected {WORLD!r}")


def pose_from_state(message: dict) -> Pose:
    """Planning pose from a ``robot_state``: CoM x, y and the mean of the feet yaws."""
    com = message["com"]
    return Pose(com["x"], com["y"], mean_angle(message["left_foot"]["yaw"], message["right_foot"]["yaw"]))


def goal_from_message(message: dict) -> Pose:
    """Goal pose from a ``goal`` message (world frame only)."""
    _require_world(message)
    return Pose(message["x"], message["y"], message["yaw"])


def obstacles_from_message(message: dict) -> Obstacles:
    """Obstacles from an ``obstacle_map`` message (world frame only)."""
    _require_world(message)
    try:
        return parse_obstacles(message, "obstacle_map")
    except MapError as e:
        raise MessageError(str(e)) from e


def goal_message(goal: Pose, header: dict) -> dict:
    """A ``goal`` message."""
    return {"header": header, "x": goal.x, "y": goal.y, "yaw": goal.yaw}


def _pose2(p: Pose) -> dict:
    return {"x": p.x, "y": p.y, "yaw": p.yaw}


def waypoints_message(goal: Pose, plan: Plan | None, header: dict) -> dict:
    """A ``waypoints`` message; without a plan the list is empty (no feasible path known)."""
    return {
        "header": header,
        "goal": _pose2(goal),
        "waypoints": [_pose2(w) for w in plan.waypoints] if plan is not None else [],
    }


def obstacle_map_message(obstacles: Obstacles, header: dict) -> dict:
    """An ``obstacle_map`` message."""
    return {
        "header": header,
        "circles": [{"x": c.x, "y": c.y, "radius": c.radius} for c in obstacles.circles],
        "polygons": [{"points": [{"x": x, "y": y} for x, y in p.points]} for p in obstacles.polygons],
    }
