"""``footfall-sim``: play Footfall's references in MuJoCo, write the model, run the robot node."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _play(a: argparse.Namespace) -> int:
    from .controller import ControllerSettings
    from .play import PlayOptions, Push, play

    settings = ControllerSettings(stabiliser=not a.no_stabiliser, feedforward=not a.no_feedforward)
    if a.kp_leg is not None:
        settings.kp_leg = a.kp_leg
    if a.kd_leg is not None:
        settings.kd_leg = a.kd_leg
    if a.torque_limit is not None:
        settings.torque_limit = a.torque_limit
    try:
        pushes = [Push.parse(p) for p in a.push]
        settings.validate()
    except ValueError as e:
        print(f"footfall-sim play: {e}", file=sys.stderr)
        return 2
    opts = PlayOptions(
        robot=a.model,
        friction=a.friction,
        com_offset=a.com_offset,
        com_offset_y=a.com_offset_y,
        timestep=a.timestep,
        pushes=pushes,
        hold=a.hold,
        cut=a.cut,
        halt=a.halt,
        duration=a.duration,
        progress=not a.quiet,
        render=Path(a.render) if a.render else None,
        render_frames=a.frames,
    )
    try:
        s = play(a.run_dir, opts, settings, a.out)
    except (FileNotFoundError, ValueError) as e:
        print(f"footfall-sim play: {e}", file=sys.stderr)
        return 2
    st, ed = s["steps"], s["end_drift"]
    rms = s["cop_vs_zmp_rms"]
    print(
        f"{s.get('scenario') or a.run_dir}: {'walked' if s['walked'] else 'FELL at %.3f s (%s)' % (s['fell_at'], s['fall_reason'])}; "
        f"steps {st['taken']}/{st['planned']} (max error {1e3 * (st['position_error_max'] or 0):.1f} mm); "
        f"end drift {1e3 * ed['feet_vs_reference_max']:.1f} mm; CoP in sole {100 * s['cop_in_sole_fraction']:.2f} %; "
        f"CoP-ZMP RMS {1e3 * rms if rms is not None else float('nan'):.1f} mm; peak torque {s['peak_torque']:.0f} N m; "
        f"wall {s['wall_time']:.1f} s"
    )
    print(f"wrote {Path(a.out or a.run_dir) / 'sim_summary.json'}")
    return 0 if s["walked"] or a.allow_fall else 1


def _model(a: argparse.Namespace) -> int:
    from .model import ModelOptions, to_mjcf

    xml = to_mjcf(ModelOptions(robot=a.model, friction=a.friction, com_offset=(a.com_offset, 0.0, 0.0)))
    if a.out:
        Path(a.out).write_text(xml)
    else:
        sys.stdout.write(xml)
    return 0


def _robot(a: argparse.Namespace) -> int:
    from .node import NodeOptions, run_node
    from .play import Push

    try:
        pushes = [Push.parse(p) for p in a.push]
    except ValueError as e:
        print(f"footfall-sim robot: {e}", file=sys.stderr)
        return 2
    return run_node(NodeOptions(
        robot=a.robot, model=a.model, connect=a.connect, listen=a.listen, zenoh_config=a.zenoh, mode=a.mode, lockstep=a.lockstep,
        publish_clock=a.publish_clock, clock_lead=a.clock_lead,
        friction=a.friction, com_offset=a.com_offset, duration=a.duration, realtime=not a.fast,
        stabiliser=not a.no_stabiliser, pushes=pushes, halt=not a.no_halt,
    ))


def _feed(a: argparse.Namespace) -> int:
    from .node import run_feed

    return run_feed(Path(a.run_dir), a.robot, a.connect, a.listen, a.lockstep, a.duration, config=a.zenoh)


def _push_table(a: argparse.Namespace) -> int:
    from .push_table import TableOptions, run_table, write

    o = TableOptions(first_onset=a.first_onset, cycle=a.cycle, onsets=a.onsets, duration=a.push_duration,
                     settle=a.settle, max_force=a.max_force, resolution=a.resolution, friction=a.friction,
                     com_offset=a.com_offset)
    run_dir = Path(a.run_dir)
    if not (run_dir / "joints.csv").is_file():
        print(f"footfall-sim push-table: {run_dir / 'joints.csv'} not found (controller simulate --filter)", file=sys.stderr)
        return 2
    try:
        table = run_table(run_dir, o, a.direction or None, a.jobs, progress=not a.quiet)
    except ValueError as e:
        print(f"footfall-sim push-table: {e}", file=sys.stderr)
        return 2
    write(Path(a.out), table)
    for d, s in table["summary"].items():
        print(f"{d}: guaranteed {s['guaranteed']:.0f} N, best {s['best']:.0f} N")
    print(f"wrote {Path(a.out) / 'push_table.json'} and push_table.png ({table['wall_time']:.0f} s)")
    return 0


def main(argv: list[str] | None = None) -> int:
    from .model import ROBOTS

    p = argparse.ArgumentParser(prog="footfall-sim", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)

    pl = sub.add_parser("play", help="play a `controller simulate --filter` output directory in MuJoCo")
    pl.add_argument("--run-dir", required=True, help="directory with joints.csv, trajectory.csv, steps.csv")
    pl.add_argument("--model", choices=sorted(ROBOTS), help="the simulated robot (default: the one joints.csv is for)")
    pl.add_argument("--out", help="output directory (default: the run directory)")
    pl.add_argument("--friction", type=float, default=1.0)
    pl.add_argument("--com-offset", type=float, default=0.0, help="trunk CoM shift along x (m), unknown to the controller")
    pl.add_argument("--com-offset-y", type=float, default=0.0)
    pl.add_argument("--push", action="append", default=[], metavar="t,fx,fy,duration",
                    help="force (N, world) on the trunk from t (s) for duration (s); repeatable")
    pl.add_argument("--no-stabiliser", action="store_true")
    pl.add_argument("--no-feedforward", action="store_true")
    pl.add_argument("--kp-leg", type=float)
    pl.add_argument("--kd-leg", type=float)
    pl.add_argument("--torque-limit", type=float)
    pl.add_argument("--timestep", type=float, default=0.001)
    pl.add_argument("--hold", type=float, default=0.0, help="s of holding the last reference after the end")
    pl.add_argument("--duration", type=float, help="stop after this many seconds")
    pl.add_argument("--cut", type=float, metavar="T", help="the references end at T s, as a lost link leaves them")
    pl.add_argument("--halt", action="store_true",
                    help="after the references end, the robot's own stop (capturing step, then standing) instead of holding")
    pl.add_argument("--render", help="PNG strip of frames of the walk")
    pl.add_argument("--frames", type=int, default=8)
    pl.add_argument("--quiet", action="store_true")
    pl.add_argument("--allow-fall", action="store_true", help="exit 0 even when the robot falls")
    pl.set_defaults(func=_play)

    mo = sub.add_parser("model", help="write the generated MJCF")
    mo.add_argument("--out")
    mo.add_argument("--model", choices=sorted(ROBOTS), default="hrp2")
    mo.add_argument("--friction", type=float, default=1.0)
    mo.add_argument("--com-offset", type=float, default=0.0)
    mo.set_defaults(func=_model)

    ro = sub.add_parser("robot", help="the Zenoh robot node (subscribes joints, publishes measured)")
    ro.add_argument("--robot", default="hrp2", help="the robot's name in the Zenoh keys (footfall/<robot>/...)")
    ro.add_argument("--model", choices=sorted(ROBOTS), default="hrp2",
                    help="the simulated robot (the controller's config must name the same: config/talos.toml for talos)")
    ro.add_argument("--connect", action="append", default=[], help="Zenoh endpoint to connect to")
    ro.add_argument("--listen", action="append", default=[], help="Zenoh endpoint to listen on")
    ro.add_argument("--mode", choices=["peer", "client"],
                    help="Zenoh mode (default peer; a client of a router reaches peers behind it)")
    ro.add_argument("-c", "--zenoh", metavar="FILE", help="Zenoh configuration file (JSON5), loaded first "
                    "(default: a peer without multicast scouting), e.g. config/zenoh/secure/sim.json5")
    ro.add_argument("--lockstep", action="store_true", help="step only as far as the received references")
    ro.add_argument("--publish-clock", action="store_true", help="publish footfall/<robot>/clock every 100 ms of sim time")
    ro.add_argument("--clock-lead", action="store_true",
                    help="publish each clock tick 100 ms early, as the simulation starts the interval it ends: a lockstep "
                    "controller computes the next references meanwhile (and sees the measured state 100 ms late)")
    ro.add_argument("--friction", type=float, default=1.0)
    ro.add_argument("--com-offset", type=float, default=0.0)
    ro.add_argument("--duration", type=float, help="stop after this much simulated time (s)")
    ro.add_argument("--fast", action="store_true", help="do not pace the simulation to the wall clock")
    ro.add_argument("--no-stabiliser", action="store_true")
    ro.add_argument("--no-halt", action="store_true",
                    help="when the references run out, hold the last one (falls) instead of the robot's own stop")
    ro.add_argument("--push", action="append", default=[], metavar="t,fx,fy,duration",
                    help="a force (N, world frame) on the trunk's CoM at simulated time t for duration s; repeatable")
    ro.set_defaults(func=_robot)

    pt = sub.add_parser("push-table", help="largest trunk push survived per direction and onset (open loop)")
    pt.add_argument("--run-dir", required=True, help="a `controller simulate --filter` output directory")
    pt.add_argument("--out", required=True, help="directory for push_table.json and push_table.png")
    pt.add_argument("--first-onset", type=float, default=4.0, help="s, the first push onset")
    pt.add_argument("--cycle", type=float, default=1.6, help="s, the gait cycle the onsets cover")
    pt.add_argument("--onsets", type=int, default=8)
    pt.add_argument("--direction", action="append", choices=["+x", "-x", "+y", "-y"], help="repeatable (write --direction=-x); default all four")
    pt.add_argument("--push-duration", type=float, default=0.1)
    pt.add_argument("--settle", type=float, default=3.0, help="s after the push without a fall")
    pt.add_argument("--max-force", type=float, default=600.0)
    pt.add_argument("--resolution", type=float, default=10.0, help="N, the bisection's resolution")
    pt.add_argument("--friction", type=float, default=1.0)
    pt.add_argument("--com-offset", type=float, default=0.0)
    pt.add_argument("--jobs", type=int, default=2, help="parallel simulations")
    pt.add_argument("--quiet", action="store_true")
    pt.set_defaults(func=_push_table)

    fe = sub.add_parser("feed", help="publish a run directory's joints.csv/trajectory.csv on Zenoh")
    fe.add_argument("--run-dir", required=True)
    fe.add_argument("--robot", default="hrp2")
    fe.add_argument("--connect", action="append", default=[])
    fe.add_argument("--listen", action="append", default=[])
    fe.add_argument("-c", "--zenoh", metavar="FILE", help="Zenoh configuration file (JSON5), loaded first")
    fe.add_argument("--lockstep", action="store_true", help="send the next 100 ms on every clock tick")
    fe.add_argument("--duration", type=float)
    fe.set_defaults(func=_feed)

    a = p.parse_args(argv)
    return a.func(a)


if __name__ == "__main__":
    sys.exit(main())
