"""Planning time on a map: median, p99 and max over seeded runs from the map's start to its goal.

    .venv/bin/python planner/bench_planning.py [--map config/maps/default.toml] [--runs 200]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from footfall_planner.maps import load_map, shipped_maps_dir  # noqa: E402
from footfall_planner.planning import Planner, PlannerConfig, path_clearance  # noqa: E402


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * len(ordered) + 0.5) - 1))]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--map", default=str(shipped_maps_dir() / "default.toml"))
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--first-seed", type=int, default=1)
    args = p.parse_args(argv)
    world = load_map(args.map)
    config = PlannerConfig()
    planner = Planner(world.bounds, world.obstacles, config)
    planner.plan(world.start, world.goal, seed=args.first_seed)
    times, lengths, counts = [], [], []
    worst_clearance = float("inf")
    for seed in range(args.first_seed, args.first_seed + args.runs):
        t0 = time.perf_counter()
        plan = planner.plan(world.start, world.goal, seed=seed)
        times.append(time.perf_counter() - t0)
        lengths.append(plan.length)
        counts.append(len(plan.waypoints))
        worst_clearance = min(worst_clearance, path_clearance(plan, world.obstacles))
    ms = [t * 1e3 for t in times]
    print(f"map {world.name}: {args.runs} seeded runs (RRT-Connect + shortcutting + coarsening)")
    print(f"planning time ms: median {statistics.median(ms):.2f}  p99 {percentile(ms, 99):.2f}  max {max(ms):.2f}  mean {statistics.fmean(ms):.2f}")
    print(f"path length m: median {statistics.median(lengths):.2f}  min {min(lengths):.2f}  max {max(lengths):.2f}")
    print(f"waypoints: median {statistics.median(counts):.0f}  max {max(counts)}")
    print(f"min clearance to obstacles m: {worst_clearance:.3f} (required {config.clearance:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
