"""Command line: ``footfall-planner`` (or ``python -m footfall_planner``)."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading

from footfall_planner.geometry import Bounds, Pose
from footfall_planner.maps import MapError, WorldMap, load_map
from footfall_planner.planning import PlannerConfig, PlanningError, Planner, Replanner

log = logging.getLogger("footfall_planner")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="footfall-planner",
        description="Global path planner for Footfall: plans coarse waypoints around obstacles (OMPL, SE2) "
        "and publishes them over Zenoh under footfall/<robot>/.",
    )
    p.add_argument("--robot", default="hrp2", help="robot name in the key expressions (default: %(default)s)")
    p.add_argument("--map", metavar="FILE", help="TOML map to load and publish on map/obstacles (see planner/README.md)")
    p.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "YAW"), help="goal to plan to and publish once the controller is seen")
    p.add_argument("--map-goal", action="store_true", help="use the goal of the --map file as --goal")
    p.add_argument("--bounds", nargs=4, type=float, metavar=("XMIN", "YMIN", "XMAX", "YMAX"), default=None,
                   help="planning bounds when no --map is given (default: -20 -20 20 20)")
    p.add_argument("--schemas", metavar="DIR", help="directory of the JSON Schema files (default: the repository's config/schemas)")
    g = p.add_argument_group("planning")
    g.add_argument("--footprint", type=float, default=0.35, help="robot footprint radius in m (default: %(default)s)")
    g.add_argument("--margin", type=float, default=0.1, help="extra clearance to obstacles in m (default: %(default)s)")
    g.add_argument("--spacing", type=float, default=0.5, help="minimum waypoint spacing in m (default: %(default)s)")
    g.add_argument("--max-spacing", type=float, default=1.0, help="maximum waypoint spacing in m (default: %(default)s)")
    g.add_argument("--stray", type=float, default=0.5, help="replan when the robot is this far from the path, m (default: %(default)s)")
    g.add_argument("--time-limit", type=float, default=1.0, help="planner time limit per attempt in s (default: %(default)s)")
    g.add_argument("--seed", type=int, help="seed OMPL's random numbers for repeatable plans")
    g.add_argument("--plan-once", action="store_true", help="plan from the map's start to its goal, print the waypoints message as JSON, exit (no Zenoh)")
    z = p.add_argument_group("zenoh")
    z.add_argument("-c", "--config", "--zenoh", dest="config", metavar="FILE", help="Zenoh configuration file (JSON5), loaded first")
    z.add_argument("-m", "--mode", choices=["peer", "client", "router"], help="Zenoh session mode")
    z.add_argument("-e", "--connect", action="append", default=[], metavar="ENDPOINT", help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    z.add_argument("-l", "--listen", action="append", default=[], metavar="ENDPOINT", help="endpoint to listen on (repeatable)")
    z.add_argument("--no-multicast-scouting", action="store_true", help="disable multicast scouting")
    p.add_argument("--publish-period", type=float, default=1.0, help="period of republishing the map and the plan, s (default: %(default)s)")
    p.add_argument("--status-period", type=float, default=10.0, help="period of the status log line, s (default: %(default)s)")
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return p


def zenoh_config(args):
    """A ``zenoh.Config`` from the Zenoh flags, like Zenoh's own tools; timestamping is switched on
    (as in every Footfall node) so that samples carry the publisher's time."""
    import zenoh

    conf = zenoh.Config.from_file(args.config) if args.config else zenoh.Config()
    if args.mode:
        conf.insert_json5("mode", json.dumps(args.mode))
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    if args.listen:
        conf.insert_json5("listen/endpoints", json.dumps(args.listen))
    if args.no_multicast_scouting:
        conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("timestamping/enabled", "true")
    return conf


def planner_config(args) -> PlannerConfig:
    return PlannerConfig(
        footprint_radius=args.footprint,
        margin=args.margin,
        time_limit=args.time_limit,
        min_spacing=args.spacing,
        max_spacing=args.max_spacing,
        stray_threshold=args.stray,
        seed=args.seed,
    )


def _plan_once(world: WorldMap, config: PlannerConfig, goal: Pose | None, schemas) -> int:
    from footfall_planner import messages as msgs

    goal = goal or world.goal
    if world.start is None or goal is None:
        log.error("--plan-once needs a start and a goal in the map (or --goal)")
        return 2
    try:
        plan = Planner(world.bounds, world.obstacles, config).plan(world.start, goal)
    except PlanningError as e:
        log.error("planning failed: %s", e)
        return 1
    message = msgs.waypoints_message(goal, plan, msgs.Headers().next("plan/waypoints"))
    schemas.validate("waypoints", message)
    print(json.dumps(message, indent=2))
    log.info("%d waypoints, %.2f m, planned in %.1f ms", len(plan.waypoints), plan.length, plan.planning_time * 1e3)
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    from footfall_planner import messages as msgs

    try:
        schemas = msgs.SchemaSet(args.schemas)
        world = load_map(args.map) if args.map else None
        config = planner_config(args)
    except (FileNotFoundError, MapError, ValueError) as e:
        log.error("%s", e)
        return 2
    goal = Pose(*args.goal) if args.goal else None
    if args.map_goal:
        if world is None or world.goal is None:
            log.error("--map-goal needs a --map with a [goal]")
            return 2
        goal = goal or world.goal
    if args.plan_once:
        if world is None:
            log.error("--plan-once needs --map")
            return 2
        return _plan_once(world, config, goal, schemas)
    if world is not None:
        bounds = world.bounds
    else:
        b = args.bounds or (-20.0, -20.0, 20.0, 20.0)
        bounds = Bounds(b[0], b[2], b[1], b[3])
    return run_node(args, schemas, world, bounds, config, goal)


def run_node(args, schemas, world, bounds, config, goal) -> int:
    """Open the Zenoh session and run the node until SIGINT or SIGTERM."""
    import zenoh

    from footfall_planner.node import PlannerNode

    stop = threading.Event()

    def on_signal(signum, _frame):
        log.info("received %s, shutting down", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        session = zenoh.open(zenoh_config(args))
    except zenoh.ZError as e:
        log.error("cannot open the Zenoh session: %s", e)
        return 1
    try:
        replanner = Replanner(bounds, world.obstacles if world else None, config)
        node = PlannerNode(
            session,
            replanner,
            schemas,
            robot=args.robot,
            world_map=world,
            goal=goal,
            publish_period=args.publish_period,
            status_period=args.status_period,
        )
        node.start()
        try:
            node.run(stop)
        finally:
            node.close()
    finally:
        session.close()
    log.info("session closed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
