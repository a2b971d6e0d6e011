import math
import time

import pytest

from footfall_planner.geometry import Bounds, Circle, Obstacles, Polygon, Pose
from footfall_planner.planning import Planner, PlannerConfig, PlanningError, Replanner, path_clearance

CONFIG = PlannerConfig(seed=1)
CLEARANCE = CONFIG.footprint_radius + CONFIG.margin
STEP = 0.005


def independent_clearance(obstacles, p):
    """Distance from p to the obstacles, computed without the planner's geometry code."""
    best = math.inf
    for c in obstacles.circles:
        best = min(best, math.hypot(p[0] - c.x, p[1] - c.y) - c.radius)
    for poly in obstacles.polygons:
        pts = poly.points
        n = len(pts)
        # Convex polygon: inside iff on the same side of every edge.
        sides = [
            (pts[(i + 1) % n][0] - pts[i][0]) * (p[1] - pts[i][1]) - (pts[(i + 1) % n][1] - pts[i][1]) * (p[0] - pts[i][0])
            for i in range(n)
        ]
        if all(s >= 0 for s in sides) or all(s <= 0 for s in sides):
            return -1.0
        for i in range(n):
            (x1, y1), (x2, y2) = pts[i], pts[(i + 1) % n]
            dx, dy = x2 - x1, y2 - y1
            t = max(0.0, min(1.0, ((p[0] - x1) * dx + (p[1] - y1) * dy) / (dx * dx + dy * dy)))
            best = min(best, math.hypot(p[0] - x1 - t * dx, p[1] - y1 - t * dy))
    return best


def dense_min_clearance(plan, obstacles):
    """Minimum clearance over points every 5 mm along every segment of the plan."""
    worst = math.inf
    pts = plan.polyline
    for a, b in zip(pts, pts[1:]):
        n = max(1, math.ceil(math.dist(a, b) / STEP))
        for k in range(n + 1):
            p = (a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
            worst = min(worst, independent_clearance(obstacles, p))
    return worst


def test_every_shipped_map_gets_a_collision_free_path(shipped_map):
    planner = Planner(shipped_map.bounds, shipped_map.obstacles, CONFIG)
    plan = planner.plan(shipped_map.start, shipped_map.goal)
    assert dense_min_clearance(plan, shipped_map.obstacles) >= CLEARANCE - 1e-9
    assert path_clearance(plan, shipped_map.obstacles) >= CLEARANCE - 1e-9
    assert all(shipped_map.bounds.contains(p) for p in plan.polyline)
    last = plan.waypoints[-1]
    assert (last.x, last.y, last.yaw) == (shipped_map.goal.x, shipped_map.goal.y, shipped_map.goal.yaw)
    gaps = [math.dist(a, b) for a, b in zip(plan.polyline, plan.polyline[1:])]
    assert max(gaps) <= CONFIG.max_spacing + 1e-9
    # Coarse: no more waypoints than one per half metre of path, plus the corners.
    assert len(plan.waypoints) <= math.ceil(plan.length / CONFIG.min_spacing) + 2
    straight = math.dist((shipped_map.start.x, shipped_map.start.y), (shipped_map.goal.x, shipped_map.goal.y))
    assert straight < plan.length < 3 * straight


def test_many_seeds_stay_clear_and_coarse_on_every_map(shipped_map):
    planner = Planner(shipped_map.bounds, shipped_map.obstacles, CONFIG)
    for seed in range(2, 12):
        plan = planner.plan(shipped_map.start, shipped_map.goal, seed=seed)
        assert dense_min_clearance(plan, shipped_map.obstacles) >= CLEARANCE - 1e-9, seed
        gaps = [math.dist(a, b) for a, b in zip(plan.polyline, plan.polyline[1:])]
        # Coarse: close corners are merged, dropped or stretched where that stays clear.
        assert 0.3 <= min(gaps) and max(gaps) <= CONFIG.max_spacing + 1e-9, (seed, gaps)


def test_waypoint_yaws_follow_the_path(default_map):
    plan = Planner(default_map.bounds, default_map.obstacles, CONFIG).plan(default_map.start, default_map.goal)
    pts = plan.polyline
    for (a, b), w in zip(zip(pts, pts[1:]), plan.waypoints[:-1]):
        assert w.yaw == pytest.approx(math.atan2(b[1] - a[1], b[0] - a[0]))


def test_seeded_runs_repeat_exactly(shipped_map):
    planner = Planner(shipped_map.bounds, shipped_map.obstacles, CONFIG)
    runs = [planner.plan(shipped_map.start, shipped_map.goal, seed=42).waypoints for _ in range(3)]
    other = Planner(shipped_map.bounds, shipped_map.obstacles, CONFIG)
    runs.append(other.plan(shipped_map.start, shipped_map.goal, seed=42).waypoints)
    assert all(r == runs[0] for r in runs)


def test_different_seeds_give_different_paths(default_map):
    planner = Planner(default_map.bounds, default_map.obstacles, CONFIG)
    paths = {planner.plan(default_map.start, default_map.goal, seed=s).waypoints for s in range(1, 9)}
    assert len(paths) > 1


def test_goal_inside_an_obstacle_is_a_clear_error(default_map):
    c = default_map.obstacles.circles[0]
    planner = Planner(default_map.bounds, default_map.obstacles, CONFIG)
    t0 = time.monotonic()
    with pytest.raises(PlanningError, match=r"goal .* inside circle #0"):
        planner.plan(default_map.start, Pose(c.x, c.y, 0.0))
    with pytest.raises(PlanningError, match=r"goal .* 0\.1\d m from circle #0"):
        planner.plan(default_map.start, Pose(c.x + c.radius + 0.15, c.y, 0.0))
    assert time.monotonic() - t0 < 0.5


def test_goal_inside_a_polygon_and_out_of_bounds():
    poly = Polygon(((2.0, -0.5), (3.0, -0.5), (3.0, 0.5), (2.0, 0.5)))
    planner = Planner(Bounds(-1, 5, -2, 2), Obstacles((), (poly,)), CONFIG)
    with pytest.raises(PlanningError, match="inside polygon #0"):
        planner.plan(Pose(0, 0), Pose(2.5, 0.0))
    with pytest.raises(PlanningError, match="outside the map bounds"):
        planner.plan(Pose(0, 0), Pose(7.0, 0.0))


def test_enclosed_goal_fails_within_the_time_limit():
    ring = tuple(Circle(3.0 + 1.0 * math.cos(a), 1.0 * math.sin(a), 0.3) for a in [k * math.pi / 6 for k in range(12)])
    config = PlannerConfig(seed=1, time_limit=0.3, attempts=2)
    planner = Planner(Bounds(-1, 6, -3, 3), Obstacles(ring), config)
    goal = Pose(3.0, 0.0)
    assert planner.point_valid((goal.x, goal.y))
    t0 = time.monotonic()
    with pytest.raises(PlanningError, match=r"no path .* after 2 attempt\(s\): no path found within 0\.30 s"):
        planner.plan(Pose(0, 0), goal)
    assert time.monotonic() - t0 < 3.0


def test_start_too_close_to_an_obstacle_leaves_via_a_clear_point(default_map):
    c = default_map.obstacles.circles[0]
    start = Pose(c.x - c.radius - 0.3, c.y, 0.0)
    planner = Planner(default_map.bounds, default_map.obstacles, CONFIG)
    assert not planner.point_valid((start.x, start.y))
    plan = planner.plan(start, default_map.goal)
    assert plan.notes and "leaving via" in plan.notes[0]
    pts = plan.polyline
    assert math.dist(pts[0], pts[1]) <= CONFIG.max_escape + 1e-9
    rest = plan.__class__(Pose(*pts[1]), plan.goal, plan.waypoints[1:], 0.0)
    assert dense_min_clearance(rest, default_map.obstacles) >= CLEARANCE - 1e-9


def test_start_deep_inside_an_obstacle_is_an_error(default_map):
    c = default_map.obstacles.circles[1]
    with pytest.raises(PlanningError, match="start .* no clear point"):
        Planner(default_map.bounds, default_map.obstacles, CONFIG).plan(Pose(c.x, c.y), default_map.goal)


def make_replanner(world, **kw):
    r = Replanner(world.bounds, world.obstacles, PlannerConfig(seed=5, **kw))
    r.set_pose(world.start)
    r.set_goal(world.goal)
    return r


def test_replanner_plans_once_then_waits(default_map):
    r = make_replanner(default_map)
    assert r.pending == "goal changed"
    first = r.update(0.0)
    assert first is not None and r.pending is None
    assert r.update(0.1) is None
    r.set_goal(default_map.goal)
    r.set_obstacles(default_map.obstacles)
    r.set_pose(default_map.start)
    assert r.pending is None and r.update(0.2) is None
    assert r.replans == 1


def test_replanner_replans_on_map_change(default_map):
    r = make_replanner(default_map)
    plan = r.update(0.0)
    # Drop a new post on the middle of the current path.
    mid = plan.polyline[len(plan.polyline) // 2]
    blocked = Obstacles(default_map.obstacles.circles + (Circle(mid[0], mid[1], 0.25),), ())
    assert path_clearance(plan, blocked) < CLEARANCE
    assert r.set_obstacles(blocked)
    assert r.pending == "map changed"
    new = r.update(1.0)
    assert new is not None and new != plan
    assert dense_min_clearance(new, blocked) >= CLEARANCE - 1e-9


def test_replanner_replans_on_goal_change(default_map):
    r = make_replanner(default_map)
    r.update(0.0)
    goal = Pose(0.5, 2.5, 1.0)
    assert r.set_goal(goal)
    new = r.update(1.0)
    assert new is not None and new.goal == goal and new.waypoints[-1] == goal


def test_replanner_replans_when_straying(default_map):
    r = make_replanner(default_map, stray_threshold=0.4)
    plan = r.update(0.0)
    a, b = plan.polyline[0], plan.polyline[1]
    on_path = Pose((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, 0.0)
    r.set_pose(on_path)
    assert r.pending is None and r.update(0.5) is None
    # 0.3 m off the path: within the threshold.
    nx, ny = -(b[1] - a[1]) / math.dist(a, b), (b[0] - a[0]) / math.dist(a, b)
    r.set_pose(Pose(on_path.x + 0.3 * nx, on_path.y + 0.3 * ny))
    assert r.pending is None
    stray = Pose(on_path.x - 0.6 * nx, on_path.y - 0.6 * ny)
    r.set_pose(stray)
    assert r.deviation() > 0.4
    assert r.pending is not None and r.pending.startswith("strayed")
    new = r.update(1.0)
    assert new is not None and new.start == stray
    assert r.deviation() == 0.0 and r.pending is None


def test_replanner_failure_is_retried_with_backoff(default_map):
    r = make_replanner(default_map, retry_period=1.0)
    c = default_map.obstacles.circles[0]
    r.set_goal(Pose(c.x, c.y))
    with pytest.raises(PlanningError):
        r.update(10.0)
    assert r.plan is None and "inside" in r.last_error
    assert r.update(10.5) is None
    with pytest.raises(PlanningError):
        r.update(11.1)
    assert r.retry_wait() == 2.0
    assert r.update(13.0) is None
    with pytest.raises(PlanningError):
        r.update(13.2)
    assert r.retry_wait() == 4.0
    r.set_goal(default_map.goal)
    assert r.retry_wait() == 0.0
    assert r.update(11.2) is not None and r.last_error is None


def test_replanner_waits_for_inputs(default_map):
    r = Replanner(default_map.bounds, None, PlannerConfig(seed=1))
    r.set_goal(default_map.goal)
    assert r.update(0.0) is None
    r.set_obstacles(default_map.obstacles)
    assert r.update(0.0) is None
    r.set_pose(default_map.start)
    assert r.update(0.0) is not None


def test_seeded_replanner_sequences_repeat(default_map):
    def run():
        r = make_replanner(default_map)
        out = [r.update(0.0).waypoints]
        r.set_goal(Pose(0.5, 2.5, 1.0))
        out.append(r.update(1.0).waypoints)
        return out

    assert run() == run()


def test_config_is_checked():
    with pytest.raises(ValueError):
        PlannerConfig(min_spacing=2.0, max_spacing=1.0)
    with pytest.raises(ValueError):
        PlannerConfig(footprint_radius=-0.1)
