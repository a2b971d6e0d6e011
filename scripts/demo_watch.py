"""Watches a Footfall run until the robot stands at the goal, then prints a summary and writes a
top-view plot (matplotlib) and the summary as JSON. With a simulated robot publishing ``measured``
(``footfall-sim robot``), the summary has a ``robot`` block: whether it fell, where its measured
CoM ended, how closely it tracked the controller's CoM.

    demo_watch.py --connect tcp/127.0.0.1:17680 --map config/maps/default.toml --out out/demo

Exit status 0 if the robot reached the goal and stopped (and the simulated robot, if any, did not
fall), 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tomllib
from pathlib import Path

from footfall_client import Client

MARGIN = 0.4  # config/hrp2.toml [obstacles] security_margin


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--connect", action="append", default=[], help="endpoint (repeatable)")
    p.add_argument("--zenoh", metavar="FILE", help="Zenoh config file, loaded first (e.g. the secure profile's recorder.json5)")
    p.add_argument("--robot", default="hrp2")
    p.add_argument("--map", required=True, help="map TOML: obstacles and goal")
    p.add_argument("--out", default="out/demo")
    p.add_argument("--timeout", type=float, default=180.0, help="give up after this many seconds")
    p.add_argument("--tolerance", type=float, default=0.15, help="goal reached within this distance (m)")
    p.add_argument("--ready-file", help="touch this file once connected")
    a = p.parse_args(argv)
    if not (a.connect or a.zenoh):
        p.error("give --connect ENDPOINT or --zenoh FILE")
    return a


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def segment_distance(p, a, b) -> float:
    (px, py), (ax, ay), (bx, by) = p, a, b
    dx, dy = bx - ax, by - ay
    t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy or 1.0)))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def polygon_distance(p, points) -> float:
    """Distance from point ``p`` to a convex polygon (0 inside)."""
    n = len(points)
    cross = [(points[(i + 1) % n][0] - points[i][0]) * (p[1] - points[i][1]) - (points[(i + 1) % n][1] - points[i][1]) * (p[0] - points[i][0]) for i in range(n)]
    if all(c >= 0 for c in cross) or all(c <= 0 for c in cross):
        return 0.0
    return min(segment_distance(p, points[i], points[(i + 1) % n]) for i in range(n))


def obstacle_distance(p, world: dict) -> float:
    """Distance from ``p`` to the nearest obstacle edge of the map (inf without obstacles)."""
    d = [math.hypot(p[0] - c["x"], p[1] - c["y"]) - c["radius"] for c in world.get("circles", [])]
    d += [polygon_distance(p, q["points"]) for q in world.get("polygons", [])]
    return min(d, default=math.inf)


def main(argv=None) -> int:
    args = parse_args(argv)
    world = tomllib.loads(Path(args.map).read_text())
    goal = world["goal"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    client = Client(args.connect, robot=args.robot, config=args.zenoh)
    client.subscribe("state", "diagnostics", "plan/footsteps", "plan/waypoints", "measured")
    client.wait_connected(30.0)
    if args.ready_file:
        Path(args.ready_file).touch()
    t0 = time.monotonic()
    reached = None
    while time.monotonic() - t0 < args.timeout:
        time.sleep(0.2)
        s = client["state"].last()
        if any(m["fallen"] for m in client["measured"].messages()[-10:]):
            break
        if s is None or s["mode"] != "standing":
            continue
        walked = any(m["mode"] == "walking" for m in client["state"].messages()[-4000:])
        d = math.hypot(s["com"]["x"] - goal["x"], s["com"]["y"] - goal["y"])
        if walked and d <= args.tolerance:
            reached = s
            break
    states = client["state"].messages()
    plans = client["plan/footsteps"].messages()
    diag = client["diagnostics"].last() or {}
    waypoints = client["plan/waypoints"].last()
    measured = client["measured"].messages()
    bad = sum(len(client[t].bad) for t in client.received)
    client.close()

    xy = [(m["com"]["x"], m["com"]["y"]) for m in states]
    length = sum(math.dist(a, b) for a, b in zip(xy, xy[1:]))
    walking = [m["t"] for m in states if m["mode"] != "standing"]
    landed = []
    for p in plans:
        f = p["support_foot"]
        if not landed or (f["x"], f["y"]) != landed[-1][1:3]:
            landed.append((f["side"], f["x"], f["y"], f["yaw"]))
    mids = [((a[1] + b[1]) / 2, (a[2] + b[2]) / 2) for a, b in zip(landed, landed[1:])]
    stance_path = sum(math.dist(a, b) for a, b in zip(mids, mids[1:]))
    clearances = [d for _, x, y, _ in landed if math.isfinite(d := obstacle_distance((x, y), world))]
    com_clear = [d for p in xy if math.isfinite(d := obstacle_distance(p, world))]
    final = states[-1] if states else None
    summary = {
        "reached_goal": reached is not None,
        "goal": goal,
        "final_com": {"x": final["com"]["x"], "y": final["com"]["y"]} if final else None,
        "final_yaw": wrap((final["left_foot"]["yaw"] + final["right_foot"]["yaw"]) / 2) if final else None,
        "goal_error_m": math.hypot(final["com"]["x"] - goal["x"], final["com"]["y"] - goal["y"]) if final else None,
        "distance_m": round(stance_path, 3),
        "com_path_m": round(length, 3),
        "walk_time_s": round(walking[-1] - walking[0], 2) if walking else 0.0,
        "sim_time_s": final["t"] if final else 0.0,
        "steps": len(landed),
        "min_step_clearance_m": round(min(clearances), 3) if clearances else None,
        "min_step_clearance_to_keep_out_m": round(min(clearances) - MARGIN, 3) if clearances else None,
        "min_com_clearance_m": round(min(com_clear), 3) if com_clear else None,
        "fallbacks": diag.get("fallbacks"),
        "qp_failures": diag.get("qp_failures"),
        "deadline_misses": diag.get("deadline_misses"),
        "rejected_messages": diag.get("rejected_messages"),
        "solve_us_median": diag.get("solve_us_median"),
        "solve_us_p99": diag.get("solve_us_p99"),
        "iterations": diag.get("iterations"),
        "non_finite_or_bad_payloads": bad,
        "states_received": len(states),
    }
    robot = robot_summary(measured, states, goal, len(landed))
    summary["robot"] = robot
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot(out / "walk.png", world, xy, landed, waypoints, summary, [(m["com"]["x"], m["com"]["y"]) for m in measured])
    for k, v in summary.items():
        if k != "robot":
            print(f"  {k:34s} {v}")
    for k, v in (robot or {}).items():
        print(f"  robot {k:28s} {v}")
    return 0 if reached is not None and not (robot and robot["fallen"]) else 1


def robot_summary(measured: list[dict], states: list[dict], goal: dict, support_changes: int) -> dict | None:
    """The simulated robot's walk (``measured``) against the controller's (``state``), matched by
    time (the same clock in lockstep); None without a robot. ``support_changes``: the support feet
    of the controller's plans, the first (initial) one included; a robot that takes every step has as
    many touchdowns (a sole's contact coming on; the demo: 33 and 33)."""
    if not measured:
        return None
    touchdowns = 0
    for side in ("left", "right"):
        on = [m["contacts"][side]["in_contact"] for m in measured]
        touchdowns += sum(1 for a, b in zip(on, on[1:]) if b and not a)
    by_t = {round(m["t"], 3): m for m in states}
    errors = [math.hypot(m["com"]["x"] - s["com"]["x"], m["com"]["y"] - s["com"]["y"])
              for m in measured if (s := by_t.get(round(m["t"], 3))) is not None]
    last = measured[-1]
    fell = [m["t"] for m in measured if m["fallen"]]
    return {
        "fallen": bool(fell),
        "fell_at_s": fell[0] if fell else None,
        "measured_messages": len(measured),
        "sim_time_s": last["t"],
        "final_com": {"x": last["com"]["x"], "y": last["com"]["y"]},
        "goal_error_m": math.hypot(last["com"]["x"] - goal["x"], last["com"]["y"] - goal["y"]),
        "min_base_height_m": min(m["base"]["z"] for m in measured),
        "com_tracking_matched": len(errors),
        "com_tracking_rms_m": math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else None,
        "com_tracking_max_m": max(errors) if errors else None,
        "final_com_tracking_m": errors[-1] if errors else None,
        "cop_valid_fraction": sum(m["cop"]["valid"] for m in measured) / len(measured),
        "touchdowns": touchdowns,
        "controller_support_changes": support_changes,
    }


def plot(path: Path, world: dict, xy, landed, waypoints, summary, measured_xy=()) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon, Rectangle

    fig, ax = plt.subplots(figsize=(9, 7))
    for c in world.get("circles", []):
        ax.add_patch(Circle((c["x"], c["y"]), c["radius"], color="0.35"))
        ax.add_patch(Circle((c["x"], c["y"]), c["radius"] + MARGIN, fill=False, ls="--", color="0.6"))
    for p in world.get("polygons", []):
        ax.add_patch(Polygon(p["points"], color="0.35"))
    for side, x, y, yaw in landed:
        r = Rectangle((-0.1086, -0.069), 0.2172, 0.138, color="tab:red" if side == "right" else "tab:blue", alpha=0.5)
        r.set_transform(matplotlib.transforms.Affine2D().rotate(yaw).translate(x, y) + ax.transData)
        ax.add_patch(r)
    if xy:
        ax.plot([p[0] for p in xy], [p[1] for p in xy], color="k", lw=1, label="CoM (controller)")
    if measured_xy:
        ax.plot([p[0] for p in measured_xy], [p[1] for p in measured_xy], "--", color="tab:orange", lw=1,
                label="CoM (simulated robot, measured)")
    if waypoints and waypoints["waypoints"]:
        ax.plot([w["x"] for w in waypoints["waypoints"]], [w["y"] for w in waypoints["waypoints"]], "o:", color="tab:green", ms=4, label="last waypoints")
    g = world["goal"]
    ax.plot([g["x"]], [g["y"]], "*", color="gold", ms=18, mec="k", label="goal")
    if "start" in world:
        ax.plot([world["start"]["x"]], [world["start"]["y"]], "s", color="tab:purple", label="start")
    b = world.get("bounds")
    if b:
        ax.set_xlim(*b["x"])
        ax.set_ylim(*b["y"])
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    ax.set_title(
        f"{world.get('name', 'map')}: {summary['distance_m']:.2f} m in {summary['walk_time_s']:.1f} s, {summary['steps']} steps, "
        f"min step clearance {summary['min_step_clearance_m']} m, fallbacks {summary['fallbacks']}"
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
