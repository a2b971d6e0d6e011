"""Global path planning in SE2 with OMPL (RRT-Connect and shortcutting), and replanning triggers.

The robot is a disc of ``footprint_radius`` that must stay ``margin`` clear of every obstacle; its
yaw does not affect validity. States and motions are checked exactly (point and swept-segment
distances to every obstacle), not by sampling. This module has no Zenoh dependency.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from footfall_planner.geometry import Bounds, Obstacles, Point, Pose, polyline_distance

log = logging.getLogger(__name__)

ou.setLogLevel(ou.LogLevel.LOG_WARN)


class PlanningError(RuntimeError):
    """No plan could be made; the message says why."""


@dataclass(frozen=True)
class PlannerConfig:
    """Planner parameters (lengths in metres, times in seconds)."""

    footprint_radius: float = 0.35
    margin: float = 0.1
    time_limit: float = 1.0
    min_spacing: float = 0.5
    max_spacing: float = 1.0
    stray_threshold: float = 0.5
    goal_tolerance: float = 0.1
    max_escape: float = 0.5
    retry_period: float = 1.0
    max_retry_period: float = 30.0
    attempts: int = 3
    seed: int | None = None

    def __post_init__(self) -> None:
        if self.footprint_radius < 0 or self.margin < 0:
            raise ValueError("footprint radius and margin must be >= 0")
        if not (0 < self.min_spacing <= self.max_spacing):
            raise ValueError("need 0 < min_spacing <= max_spacing")
        if self.time_limit <= 0 or self.attempts < 1:
            raise ValueError("time_limit must be > 0 and attempts >= 1")

    @property
    def clearance(self) -> float:
        """Required distance from the robot's centre to any obstacle."""
        return self.footprint_radius + self.margin


@dataclass(frozen=True)
class Plan:
    """A collision-free polyline from ``start`` to ``goal`` and its coarse waypoints."""

    start: Pose
    goal: Pose
    waypoints: tuple[Pose, ...]
    planning_time: float
    iterations: int = 1
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def polyline(self) -> list[Point]:
        """The path as points, the start first, the goal last."""
        return [(self.start.x, self.start.y)] + [(w.x, w.y) for w in self.waypoints]

    @property
    def length(self) -> float:
        """Length of the path in metres."""
        pts = self.polyline
        return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts, pts[1:]))


def set_seed(seed: int) -> None:
    """Seed OMPL's random number generators (quietly: OMPL warns once any RNG exists)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(max(1, int(seed)))
    finally:
        ou.setLogLevel(level)


def _describe(obstacles: Obstacles, p: Point) -> str:
    o, i = obstacles.nearest(p)
    if o is None:
        return "no obstacle"
    if hasattr(o, "radius"):
        return f"circle #{i} at ({o.x:.2f}, {o.y:.2f}) r={o.radius:.2f}"
    return f"polygon #{i - len(obstacles.circles)}"


class Planner:
    """Plans collision-free SE2 paths on one map."""

    def __init__(self, bounds: Bounds, obstacles: Obstacles, config: PlannerConfig | None = None):
        self.bounds = bounds
        self.obstacles = obstacles
        self.config = config or PlannerConfig()

    def point_valid(self, p: Point) -> bool:
        """True if the robot centred at ``p`` is inside the bounds and clear of every obstacle."""
        return self.bounds.contains(p) and self.obstacles.clearance(p) >= self.config.clearance

    def segment_valid(self, a: Point, b: Point) -> bool:
        """Exact check: the footprint swept along ``ab`` keeps the margin to every obstacle."""
        return (
            self.bounds.contains(a)
            and self.bounds.contains(b)
            and self.obstacles.segment_clearance(a, b) >= self.config.clearance - 1e-9
        )

    def _check_goal(self, goal: Pose) -> None:
        p = (goal.x, goal.y)
        if not self.bounds.contains(p):
            raise PlanningError(f"goal ({goal.x:.2f}, {goal.y:.2f}) is outside the map bounds {self.bounds}")
        d = self.obstacles.clearance(p)
        if d < self.config.clearance:
            where = "inside" if d < 0 else f"{d:.2f} m from"
            raise PlanningError(
                f"goal ({goal.x:.2f}, {goal.y:.2f}) is {where} {_describe(self.obstacles, p)}; "
                f"the robot needs {self.config.clearance:.2f} m (footprint + margin)"
            )

    def _escape(self, start: Pose) -> Point | None:
        """The nearest valid point to an invalid start, within ``max_escape``, or None."""
        step = 0.02
        r = step
        while r <= self.config.max_escape + 1e-9:
            n = max(16, int(2 * math.pi * r / step))
            best = None
            for k in range(n):
                a = 2 * math.pi * k / n
                p = (start.x + r * math.cos(a), start.y + r * math.sin(a))
                if self.point_valid(p):
                    d = self.obstacles.clearance(p)
                    if best is None or d > best[0]:
                        best = (d, p)
            if best is not None:
                return best[1]
            r += step
        return None

    def plan(self, start: Pose, goal: Pose, seed: int | None = None) -> Plan:
        """Plan from ``start`` to ``goal``; raise :class:`PlanningError` with the reason on failure."""
        t0 = time.perf_counter()
        seed = self.config.seed if seed is None else seed
        if seed is not None:
            set_seed(seed)
        self._check_goal(goal)
        notes: list[str] = []
        origin = (start.x, start.y)
        if not self.point_valid(origin):
            if not self.bounds.contains(origin):
                raise PlanningError(f"start ({start.x:.2f}, {start.y:.2f}) is outside the map bounds {self.bounds}")
            escape = self._escape(start)
            if escape is None:
                raise PlanningError(
                    f"start ({start.x:.2f}, {start.y:.2f}) is within {self.config.clearance:.2f} m of "
                    f"{_describe(self.obstacles, origin)} and no clear point is within "
                    f"{self.config.max_escape:.2f} m"
                )
            notes.append(f"start too close to {_describe(self.obstacles, origin)}: leaving via {escape[0]:.2f}, {escape[1]:.2f}")
            origin = escape
        last_error = ""
        for attempt in range(1, self.config.attempts + 1):
            points = self._solve(origin, goal)
            if points is None:
                last_error = f"no path found within {self.config.time_limit:.2f} s"
                continue
            if origin != (start.x, start.y):
                points.insert(0, (start.x, start.y))
            points = self._coarsen(points)
            bad = [i for i, (a, b) in enumerate(zip(points, points[1:])) if not self.segment_valid(a, b)]
            if origin != (start.x, start.y):
                bad = [i for i in bad if i != 0]
            if bad:
                last_error = f"segment {bad[0]} of the solution is not clear"
                log.debug("attempt %d: %s", attempt, last_error)
                continue
            return Plan(
                start=start,
                goal=goal,
                waypoints=_with_yaws(points, goal),
                planning_time=time.perf_counter() - t0,
                iterations=attempt,
                notes=tuple(notes),
            )
        raise PlanningError(
            f"no path from ({start.x:.2f}, {start.y:.2f}) to ({goal.x:.2f}, {goal.y:.2f}) after "
            f"{self.config.attempts} attempt(s): {last_error}"
        )

    def _merge_corners(self, a: Point, b: Point, c: Point, d: Point) -> Point | None:
        """One clear vertex replacing the close corners ``b``, ``c`` of ``a-b-c-d``, or None.

        Tries where the lines ``ab`` and ``dc`` meet (outside the corners), then the midpoint.
        """
        candidates = []
        x = _line_intersection(a, b, d, c)
        if x is not None and math.dist(x, b) <= self.config.max_spacing:
            candidates.append(x)
        candidates.append(((b[0] + c[0]) / 2, (b[1] + c[1]) / 2))
        for m in candidates:
            if self.point_valid(m) and self.segment_valid(a, m) and self.segment_valid(m, d):
                return m
        return None

    def _stretch(self, fixed: Point, near: Point, other: Point) -> Point:
        """Move ``near`` away from the endpoint ``fixed`` to ``min_spacing`` along their line, if
        both segments stay clear; else return it unchanged."""
        d = math.dist(fixed, near)
        if d >= self.config.min_spacing or d == 0.0:
            return near
        k = self.config.min_spacing / d
        q = (fixed[0] + (near[0] - fixed[0]) * k, fixed[1] + (near[1] - fixed[1]) * k)
        if self.point_valid(q) and self.segment_valid(fixed, q) and self.segment_valid(q, other):
            return q
        return near

    def _solve(self, origin: Point, goal: Pose) -> list[Point] | None:
        space = ob.SE2StateSpace()
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, self.bounds.xmin)
        bounds.setHigh(0, self.bounds.xmax)
        bounds.setLow(1, self.bounds.ymin)
        bounds.setHigh(1, self.bounds.ymax)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(lambda s: self.point_valid((s.getX(), s.getY())))
        si = ss.getSpaceInformation()
        validator = _SegmentValidator(si, self)
        si.setMotionValidator(validator)
        start = space.allocState()
        start.setX(origin[0])
        start.setY(origin[1])
        start.setYaw(0.0)
        target = space.allocState()
        target.setX(goal.x)
        target.setY(goal.y)
        target.setYaw(0.0)
        ss.setStartAndGoalStates(start, target)
        ss.setPlanner(og.RRTConnect(si))
        status = ss.solve(self.config.time_limit)
        if not (bool(status) and ss.haveExactSolutionPath()):
            return None
        path = ss.getSolutionPath()
        simplifier = og.PathSimplifier(si)
        for _ in range(5):
            changed = simplifier.reduceVertices(path)
            changed = simplifier.partialShortcutPath(path) or changed
            if not changed:
                break
        simplifier.reduceVertices(path)
        points = [(s.getX(), s.getY()) for s in path.getStates()]
        points[0], points[-1] = origin, (goal.x, goal.y)
        return points

    def _coarsen(self, points: list[Point]) -> list[Point]:
        """Drop vertices closer than ``min_spacing`` where that stays clear, split long segments."""
        pts = list(points)
        i = 1
        while i < len(pts) - 1 and len(pts) > 2:
            near_prev = math.dist(pts[i - 1], pts[i]) < self.config.min_spacing
            near_next = math.dist(pts[i], pts[i + 1]) < self.config.min_spacing
            if (near_prev or near_next) and self.segment_valid(pts[i - 1], pts[i + 1]):
                del pts[i]
            else:
                i += 1
        i = 1
        while i < len(pts) - 2:
            merged = None
            if math.dist(pts[i], pts[i + 1]) < self.config.min_spacing:
                merged = self._merge_corners(pts[i - 1], pts[i], pts[i + 1], pts[i + 2])
            if merged is not None:
                pts[i : i + 2] = [merged]
            else:
                i += 1
        if len(pts) > 2:
            pts[1] = self._stretch(pts[0], pts[1], pts[2])
            pts[-2] = self._stretch(pts[-1], pts[-2], pts[-3])
        out = [pts[0]]
        for a, b in zip(pts, pts[1:]):
            n = max(1, math.ceil(math.dist(a, b) / self.config.max_spacing - 1e-9))
            out.extend((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(1, n + 1))
        return out


def _line_intersection(a: Point, b: Point, c: Point, d: Point) -> Point | None:
    """Intersection of the lines ``ab`` and ``cd``, or None if parallel."""
    rx, ry, sx, sy = b[0] - a[0], b[1] - a[1], d[0] - c[0], d[1] - c[1]
    den = rx * sy - ry * sx
    if abs(den) < 1e-12:
        return None
    t = ((c[0] - a[0]) * sy - (c[1] - a[1]) * sx) / den
    return (a[0] + t * rx, a[1] + t * ry)


class _SegmentValidator(ob.MotionValidator):
    """Exact motion check: the disc swept along the straight segment between two states."""

    def __init__(self, si, planner: Planner):
        super().__init__(si)
        self._planner = planner

    def checkMotion(self, s1, s2) -> bool:
        return self._planner.segment_valid((s1.getX(), s1.getY()), (s2.getX(), s2.getY()))


def _with_yaws(points: list[Point], goal: Pose) -> tuple[Pose, ...]:
    """Waypoints after the start, each facing along the segment that reaches it; the goal keeps its yaw."""
    out = []
    for a, b in zip(points, points[1:]):
        out.append(Pose(b[0], b[1], math.atan2(b[1] - a[1], b[0] - a[0])))
    if out:
        out[-1] = Pose(goal.x, goal.y, goal.yaw)
    return tuple(out)


def path_clearance(plan: Plan, obstacles: Obstacles) -> float:
    """Smallest exact distance between the plan's segments and the obstacles."""
    pts = plan.polyline
    return min((obstacles.segment_clearance(a, b) for a, b in zip(pts, pts[1:])), default=math.inf)


class Replanner:
    """Keeps a plan current: replans when the map or goal changes or the robot strays from the path.

    Feed it with :meth:`set_obstacles`, :meth:`set_goal` and :meth:`set_pose`, then call
    :meth:`update`, which replans when needed.
    """

    def __init__(self, bounds: Bounds, obstacles: Obstacles | None = None, config: PlannerConfig | None = None):
        self.config = config or PlannerConfig()
        self.bounds = bounds
        self.obstacles = obstacles
        self.goal: Pose | None = None
        self.pose: Pose | None = None
        self.plan: Plan | None = None
        self.last_error: str | None = None
        self.replans = 0
        self._pending: str | None = None
        self._failed_at: float | None = None
        self._failures = 0
        self._seed_offset = 0

    def set_obstacles(self, obstacles: Obstacles, bounds: Bounds | None = None) -> bool:
        """Use a new obstacle set; True if it differs from the current one."""
        bounds = bounds or self.bounds
        if obstacles == self.obstacles and bounds == self.bounds:
            return False
        self.obstacles, self.bounds = obstacles, bounds
        self._request("map changed")
        return True

    def set_goal(self, goal: Pose) -> bool:
        """Use a new goal; True if it differs from the current one."""
        if goal == self.goal:
            return False
        self.goal = goal
        self._request("goal changed")
        return True

    def set_pose(self, pose: Pose) -> None:
        """Record the robot's pose; request a replan if it strayed from the path."""
        self.pose = pose
        if self.plan is not None and self._pending is None:
            d = self.deviation()
            if d > self.config.stray_threshold:
                self._request(f"strayed {d:.2f} m from the path")

    def deviation(self) -> float:
        """Distance from the robot to the current path (0 without plan or pose)."""
        if self.plan is None or self.pose is None:
            return 0.0
        return polyline_distance((self.pose.x, self.pose.y), self.plan.polyline)

    def goal_reached(self) -> bool:
        """True if the robot is within ``goal_tolerance`` of the goal."""
        return (
            self.goal is not None
            and self.pose is not None
            and self.pose.distance(self.goal) <= self.config.goal_tolerance
        )

    def _request(self, reason: str) -> None:
        if self._pending is None:
            self._pending = reason
        self._failed_at = None
        self._failures = 0

    @property
    def pending(self) -> str | None:
        """Why a replan is due, or None."""
        if self._pending is None and self.plan is None and self.goal is not None:
            return "no plan yet"
        return self._pending

    def retry_wait(self) -> float:
        """Seconds to wait after the last failure before retrying."""
        if self._failures == 0:
            return 0.0
        return min(self.config.max_retry_period, self.config.retry_period * 2 ** (self._failures - 1))

    def update(self, now: float | None = None) -> Plan | None:
        """Replan if due and possible; return the new plan, or None if nothing changed.

        Raises :class:`PlanningError` when a due replan fails. Until the map or goal changes, a failed
        request is retried after ``retry_period`` seconds, doubling after every further failure up
        to ``max_retry_period``.
        """
        now = time.monotonic() if now is None else now
        reason = self.pending
        if reason is None or self.goal is None or self.pose is None or self.obstacles is None:
            return None
        if self._failed_at is not None and now - self._failed_at < self.retry_wait():
            return None
        planner = Planner(self.bounds, self.obstacles, self.config)
        seed = None if self.config.seed is None else self.config.seed + self._seed_offset
        self._seed_offset += 1
        try:
            plan = planner.plan(self.pose, self.goal, seed=seed)
        except PlanningError as e:
            self.plan = None
            self.last_error = str(e)
            self._failed_at = now
            self._failures += 1
            self._pending = reason
            raise
        log.info("replanned (%s): %d waypoints, %.2f m, %.1f ms", reason, len(plan.waypoints), plan.length, plan.planning_time * 1e3)
        self.plan, self.last_error, self._pending, self._failed_at, self._failures = plan, None, None, None, 0
        self.replans += 1
        return plan
