"""Map files: TOML with bounds, circle and polygon obstacles, and an optional start and goal."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from footfall_planner.geometry import Bounds, Circle, Obstacles, Polygon, Pose


class MapError(ValueError):
    """A map file or map message that cannot be used."""


@dataclass(frozen=True)
class WorldMap:
    """A planning map: bounds, obstacles and an optional start and goal."""

    name: str
    bounds: Bounds
    obstacles: Obstacles
    start: Pose | None = None
    goal: Pose | None = None
    frame: str = "world"


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise MapError(f"{where}: not finite")
    return float(value)


def _table(data: dict, key: str, where: str) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise MapError(f"{where}: missing table [{key}]")
    return value


def _pose(data: dict, where: str) -> Pose:
    unknown = set(data) - {"x", "y", "yaw"}
    if unknown:
        raise MapError(f"{where}: unknown keys {sorted(unknown)}")
    return Pose(
        _number(data.get("x"), f"{where}.x"),
        _number(data.get("y"), f"{where}.y"),
        _number(data.get("yaw", 0.0), f"{where}.yaw"),
    )


def parse_circle(data: dict, where: str) -> Circle:
    """A circle from ``{x, y, radius}``."""
    if not isinstance(data, dict):
        raise MapError(f"{where}: expected a table")
    radius = _number(data.get("radius"), f"{where}.radius")
    if radius <= 0.0:
        raise MapError(f"{where}.radius: must be positive")
    return Circle(_number(data.get("x"), f"{where}.x"), _number(data.get("y"), f"{where}.y"), radius)


def parse_polygon(data: dict, where: str) -> Polygon:
    """A convex polygon from ``{points = [[x, y], ...]}`` (map files) or ``{points = [{x, y}, ...]}``
    (obstacle map messages, also accepted in map files); the message requires convex."""
    if not isinstance(data, dict):
        raise MapError(f"{where}: expected a table")
    points = data.get("points")
    if not isinstance(points, list) or len(points) < 3:
        raise MapError(f"{where}.points: expected a list of at least 3 points")
    out = []
    for i, p in enumerate(points):
        at = f"{where}.points[{i}]"
        if isinstance(p, dict) and set(p) == {"x", "y"}:
            out.append((_number(p["x"], f"{at}.x"), _number(p["y"], f"{at}.y")))
        elif isinstance(p, list) and len(p) == 2:
            out.append((_number(p[0], f"{at}[0]"), _number(p[1], f"{at}[1]")))
        else:
            raise MapError(f"{at}: expected [x, y] or {{x, y}}")
    polygon = Polygon(tuple(out))
    if not polygon.is_convex():
        raise MapError(f"{where}: polygon is not convex (split it into convex parts)")
    return polygon


def parse_obstacles(data: dict, where: str = "map") -> Obstacles:
    """Obstacles from a dict with optional ``circles`` and ``polygons`` lists."""
    circles = data.get("circles", [])
    polygons = data.get("polygons", [])
    if not isinstance(circles, list) or not isinstance(polygons, list):
        raise MapError(f"{where}: circles and polygons must be lists")
    return Obstacles(
        tuple(parse_circle(c, f"{where}.circles[{i}]") for i, c in enumerate(circles)),
        tuple(parse_polygon(p, f"{where}.polygons[{i}]") for i, p in enumerate(polygons)),
    )


def parse_map(data: dict, name: str = "map") -> WorldMap:
    """A map from the parsed TOML document (see README.md for the format)."""
    unknown = set(data) - {"name", "frame", "description", "bounds", "start", "goal", "circles", "polygons"}
    if unknown:
        raise MapError(f"{name}: unknown keys {sorted(unknown)}")
    b = _table(data, "bounds", name)
    if set(b) - {"x", "y"}:
        raise MapError(f"{name}.bounds: unknown keys {sorted(set(b) - {'x', 'y'})}")
    xs, ys = b.get("x"), b.get("y")
    if not (isinstance(xs, list) and len(xs) == 2 and isinstance(ys, list) and len(ys) == 2):
        raise MapError(f"{name}.bounds: expected x = [min, max] and y = [min, max]")
    try:
        bounds = Bounds(
            _number(xs[0], f"{name}.bounds.x[0]"),
            _number(xs[1], f"{name}.bounds.x[1]"),
            _number(ys[0], f"{name}.bounds.y[0]"),
            _number(ys[1], f"{name}.bounds.y[1]"),
        )
    except ValueError as e:
        raise MapError(f"{name}.bounds: {e}") from e
    start = _pose(_table(data, "start", name), f"{name}.start") if "start" in data else None
    goal = _pose(_table(data, "goal", name), f"{name}.goal") if "goal" in data else None
    frame = data.get("frame", "world")
    if frame != "world":
        raise MapError(f"{name}.frame: only \"world\" is supported, got {frame!r}")
    return WorldMap(
        name=str(data.get("name", name)),
        bounds=bounds,
        obstacles=parse_obstacles(data, name),
        start=start,
        goal=goal,
        frame=frame,
    )


def load_map(path: str | Path) -> WorldMap:
    """Load a TOML map file."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise MapError(f"{path}: {e}") from e
    return parse_map(data, path.stem)


def shipped_maps_dir() -> Path:
    """The repository's ``config/maps`` directory."""
    return Path(__file__).resolve().parents[2] / "config" / "maps"
