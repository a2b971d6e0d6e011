"""``footfall-sim push-table``: how hard the simulated robot can be pushed while it plays a run's
references (open loop: the references do not react), per direction and onset over a gait cycle.

A push is a horizontal force on the trunk's CoM for ``duration`` seconds; the robot survives it if
it has not fallen (base below 0.5 m or tilted beyond 30 deg) ``settle`` seconds after the push
ends. Per cell (onset, direction) the largest survived force is found by bisection between 0 and
``max_force`` to ``resolution`` N; the guaranteed force of a direction is the smallest over the
onsets, the best the largest.
"""

from __future__ import annotations

import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from .play import PlayOptions, Push, play

DIRECTIONS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}


@dataclass
class TableOptions:
    first_onset: float = 4.0  # s, in steady walking
    cycle: float = 1.6  # s, the gait cycle (two steps) the onsets cover
    onsets: int = 8
    duration: float = 0.1  # s of push
    settle: float = 3.0  # s after the push without a fall
    max_force: float = 600.0  # N
    resolution: float = 10.0  # N
    friction: float = 1.0
    com_offset: float = 0.0

    def validate(self) -> None:
        if self.onsets < 1 or not all(math.isfinite(v) and v > 0 for v in
                                      (self.cycle, self.duration, self.settle, self.max_force, self.resolution)):
            raise ValueError("onsets >= 1; cycle, duration, settle, max_force and resolution must be positive")
        if self.first_onset < 0:
            raise ValueError("first_onset must be >= 0")

    def onset_times(self) -> list[float]:
        return [round(self.first_onset + k * self.cycle / self.onsets, 6) for k in range(self.onsets)]


@dataclass
class Cell:
    onset: float
    direction: str
    survived: float  # N, the largest force survived (0 if none tried survived)
    failed: float | None  # N, the smallest force that made it fall (None: none up to max_force)
    probes: int


def survives(run_dir: Path, o: TableOptions, onset: float, direction: str, force: float) -> bool:
    ux, uy = DIRECTIONS[direction]
    opts = PlayOptions(friction=o.friction, com_offset=o.com_offset,
                       pushes=[Push(onset, force * ux, force * uy, o.duration)],
                       duration=onset + o.duration + o.settle, write_outputs=False)
    return bool(play(run_dir, opts)["walked"])


def cell(run_dir: Path, o: TableOptions, onset: float, direction: str) -> Cell:
    lo, hi, probes = 0.0, None, 0
    if survives(run_dir, o, onset, direction, o.max_force):
        return Cell(onset, direction, o.max_force, None, 1)
    hi, probes = o.max_force, 1
    while hi - lo > o.resolution:
        mid = 0.5 * (lo + hi)
        probes += 1
        if survives(run_dir, o, onset, direction, mid):
            lo = mid
        else:
            hi = mid
    return Cell(onset, direction, lo, hi, probes)


def _cell(args) -> Cell:
    return cell(*args)


def run_table(run_dir: Path, o: TableOptions, directions: list[str] | None = None, jobs: int = 1,
              progress: bool = True) -> dict:
    o.validate()
    directions = directions or list(DIRECTIONS)
    unknown = [d for d in directions if d not in DIRECTIONS]
    if unknown:
        raise ValueError(f"unknown direction(s) {unknown}: use {list(DIRECTIONS)}")
    work = [(run_dir, o, t, d) for d in directions for t in o.onset_times()]
    cells: list[Cell] = []
    t0 = time.monotonic()
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        for c in pool.map(_cell, work):
            cells.append(c)
            if progress:
                print(f"  {len(cells)}/{len(work)} cells ({time.monotonic() - t0:.0f} s): {c.direction} at "
                      f"{c.onset:.2f} s survives {c.survived:.0f} N", file=sys.stderr, flush=True)
    summary = {}
    for d in directions:
        forces = [c.survived for c in cells if c.direction == d]
        summary[d] = {"guaranteed": min(forces), "best": max(forces)}
    return {"options": asdict(o), "run_dir": str(run_dir), "cells": [asdict(c) for c in cells],
            "summary": summary, "wall_time": time.monotonic() - t0}


def plot(path: Path, table: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for d, s in table["summary"].items():
        cs = sorted((c for c in table["cells"] if c["direction"] == d), key=lambda c: c["onset"])
        ax.plot([c["onset"] for c in cs], [c["survived"] for c in cs], "o-",
                label=f"{d}: guaranteed {s['guaranteed']:.0f} N, best {s['best']:.0f} N")
    o = table["options"]
    ax.set_xlabel("push onset (s)")
    ax.set_ylabel(f"largest force survived (N), {o['duration']} s push")
    ax.set_title("MuJoCo HRP-2, open loop on the references: trunk pushes over a gait cycle")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(out: Path, table: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "push_table.json").write_text(json.dumps(table, indent=2) + "\n")
    plot(out / "push_table.png", table)
