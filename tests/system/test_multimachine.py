"""Multi-machine deployment in network namespaces: a Zenoh router on one "machine", the controller,
the planner and the recorder each on their own, joined to the router's by veth pairs (10.213.i.0/24,
addresses that exist only inside these namespaces). The controller, planner and recorder connect
to the router; multicast scouting is off everywhere.

The robot walks towards the planner's goal; the controller's link is cut (its veth end in the
router namespace down): without waypoints the controller stops by itself within the command
timeout plus the stopping steps; the link comes back: it walks on. The recorder's MCAP file then
holds the topics with their schemas.

The MuJoCo robot (`footfall-sim robot`, real time) runs on the controller's machine, as a
humanoid's onboard computer runs both: it walks from the controller's joint references
(`controller run --filter`), rides through both cuts without falling, and its CoP stays in its
soles.

The controller runs in peer mode (connecting to the router and listening on its namespace's
loopback) so that an observer on the same "machine" sees it while its link is down; Zenoh clients
do not accept connections. The planner and the recorder are clients. Needs root and iproute2.
"""

from __future__ import annotations

import json
import math
import time

import pytest

from mm_net import star_of
from mm_procs import (PYTHON, REPO, Observer, Procs, bound, dist_to_goal, ensure_binaries, read_mcap, settled, speed,
                      wait_until)

OVERALL = 240.0  # s, the whole test
PUBLISH_PERIOD = 0.25  # s, the planner republishes its waypoints
COMMAND_TIMEOUT = 0.75  # s, > the publish period
STOP_STEPS_MAX = 6 * 0.8  # s: the generator stops in at most 6 steps of 0.8 s (controller/src/wpg/mod.rs STOP_MAX_STEPS)
# s after the command timeout until the feet are at rest: the step under way, then at most 6 more
# (on the planner's curved path the side-by-side test rarely ends it earlier: measured 4.5 s),
# plus real-time slack on a loaded 2-core machine.
STOP_ALLOWANCE = STOP_STEPS_MAX + 1.0
LEASE = 10.0  # s, Zenoh's default transport lease
ROBOT_CATCH_UP = 90.0  # s of wall time for the robot to simulate past the long cut's walk-on
STOP_LOG = "no command, waypoints or goal for"
ROBOT_KEY = "footfall/hrp2"
HERE = REPO / "tests" / "system"


@pytest.fixture
def star():
    yield from star_of(["controller", "planner", "recorder"])


def test_walk_cut_link_stop_restore_walk_on(star, tmp_path):
    controller_bin, bridge_bin = ensure_binaries()
    procs = Procs(tmp_path)
    mcap_path = tmp_path / "multimachine.mcap"
    ctl_h, plan_h, rec_h = (star.hosts[r] for r in ("controller", "planner", "recorder"))
    t_test = time.monotonic()
    lift = bound(OVERALL, "test_multimachine")
    figures: dict[str, float] = {}
    try:
        router = procs.start("router", star.exec(star.router_ns, PYTHON, HERE / "mm_router.py", REPO / "config/zenoh/router.json5"))
        assert wait_until(lambda: "ready" in router.stdout() or not router.running(), 20), procs.logs()
        assert router.running(), procs.logs()
        # Observers: one on the router's machine (what crosses the network), one on the
        # controller's (sees it while its link is down).
        obs_router = Observer(procs.start("observer-router", star.exec(star.router_ns, PYTHON, HERE / "mm_observer.py", "--connect", "tcp/127.0.0.1:7447"), stdout_pipe=True))
        ctl = procs.start("controller", star.exec(
            ctl_h.ns, controller_bin, "run", "--config", REPO / "config/hrp2.toml",
            "--mode", "peer", "--connect", f"tcp/{ctl_h.router_addr}:7447", "--listen", "tcp/127.0.0.1:7450",
            "--no-multicast-scouting", "--command-timeout", COMMAND_TIMEOUT, "--filter",
        ))
        assert wait_until(lambda: "liveliness" in ctl.stderr() or not ctl.running(), 20), procs.logs()
        robot = procs.start("robot", star.exec(ctl_h.ns, PYTHON, "-m", "footfall_sim.cli", "robot", "--connect", "tcp/127.0.0.1:7450"))
        assert wait_until(lambda: "footfall-sim robot:" in robot.stderr() or not robot.running(), 30), procs.logs()
        obs_ctl = Observer(procs.start("observer-controller", star.exec(ctl_h.ns, PYTHON, HERE / "mm_observer.py", "--connect", "tcp/127.0.0.1:7450", "--measured"), stdout_pipe=True))
        rec = procs.start("recorder", star.exec(
            rec_h.ns, bridge_bin, "record", "--out", mcap_path, "--key", f"{ROBOT_KEY}/**",
            "--mode", "client", "--connect", f"tcp/{rec_h.router_addr}:7447", "--no-multicast-scouting",
        ))
        assert wait_until(lambda: "recording" in rec.stderr() or not rec.running(), 20), procs.logs()
        assert obs_router.connected.wait(20) and obs_ctl.connected.wait(20), procs.logs()
        time.sleep(0.5)  # the recorder's subscription reaches the router
        planner = procs.start("planner", star.exec(
            plan_h.ns, PYTHON, "-m", "footfall_planner", "--map", REPO / "config/maps/default.toml", "--map-goal",
            "--seed", "1", "--publish-period", PUBLISH_PERIOD, "--mode", "client", "--connect", f"tcp/{plan_h.router_addr}:7447", "--no-multicast-scouting",
        ))

        # 1. It walks towards the goal.
        first = obs_ctl.wait_for(lambda m: True, 20)
        assert first is not None, procs.logs()
        d0 = dist_to_goal(first)
        t_walk = time.monotonic()
        walked = obs_ctl.wait_for(lambda m: dist_to_goal(m) < d0 - 0.5, 60)
        assert walked is not None, f"no progress towards the goal: last {obs_ctl.last()}\n{procs.logs()}"
        figures["walk 0.5 m (s)"] = walked["t"] - t_walk
        assert obs_router.wait_for(lambda m: m["t"] >= walked["t"] - 0.5, 5) is not None, "states reach the router's machine"
        assert walked["mode"] == "walking", walked

        def cut(label: str, down_for: float) -> None:
            """Cuts the controller's link for at least ``down_for`` s: it stops; restores it: it walks on."""
            timeouts_before = ctl.stderr().count(STOP_LOG)
            star.link("controller", up=False)
            t_cut = time.monotonic()
            assert wait_until(lambda: ctl.stderr().count(STOP_LOG) > timeouts_before, COMMAND_TIMEOUT + 5, step=0.01), procs.logs()
            t_request = time.monotonic()
            figures[f"{label}: command timeout after cut (s)"] = t_request - t_cut
            stopped = settled(obs_ctl, t_cut, STOP_STEPS_MAX + 5)
            assert stopped is not None, f"not stopped within {STOP_STEPS_MAX + 5:.1f} s of the command timeout: last {obs_ctl.last()}\n{procs.logs()}"
            figures[f"{label}: feet at rest (stopping) after cut (s)"] = stopped["t"] - t_cut
            rest = obs_ctl.wait_for(lambda m: speed(m) < 0.02, 5, since=stopped["t"])
            assert rest is not None, f"CoM not at rest: last {obs_ctl.last()}"
            figures[f"{label}: CoM speed < 0.02 m/s after cut (s)"] = rest["t"] - t_cut
            time.sleep(max(1.0, down_for - (time.monotonic() - t_cut)))
            during = obs_ctl.snapshot(t_cut)
            after = [m for m in during if m["t"] >= stopped["t"]]
            assert all(m["mode"] in ("stopping", "standing") for m in after), "stays stopped"
            feet_moved = max(abs(a - b) for m in after for a, b in zip(m["feet"], after[-1]["feet"]))
            assert feet_moved < 0.01, f"no step after stopping: feet moved {feet_moved:.3f} after {stopped['t'] - t_cut:.2f} s"
            drift = max(math.hypot(m["x"] - stopped["x"], m["y"] - stopped["y"]) for m in after)
            assert drift < 0.15, f"the CoM only settles between the feet (about half their distance), moved {drift:.3f} m"
            assert speed(after[-1]) < 0.05, after[-1]
            gaps = [b["t"] - a["t"] for a, b in zip(during, during[1:])]
            figures[f"{label}: largest state gap on the controller's machine during the cut (s)"] = max(gaps)
            assert max(gaps) < 0.5, "the controller keeps running and publishing while cut off"
            crossed = obs_router.snapshot(t_cut + 0.5)
            assert not crossed, f"states crossed the cut link: {crossed[:3]}"
            assert t_request - t_cut <= COMMAND_TIMEOUT + 0.5, "the command timeout counts from the last waypoints received"
            assert stopped["t"] - t_cut <= COMMAND_TIMEOUT + STOP_ALLOWANCE, (
                f"feet at rest {stopped['t'] - t_cut:.2f} s after the cut, more than the command timeout {COMMAND_TIMEOUT} s + {STOP_ALLOWANCE} s"
            )
            stopped = rest
            x_stop, y_stop = stopped["x"], stopped["y"]

            # The link comes back: it walks on.
            star.link("controller", up=True)
            t_up = time.monotonic()
            figures[f"{label}: link down (s)"] = t_up - t_cut
            moving = obs_ctl.wait_for(lambda m: m["mode"] not in ("stopping", "standing"), 30, since=t_up)
            assert moving is not None, f"did not start again: last {obs_ctl.last()}\n{procs.logs()}"
            figures[f"{label}: walking again after restore (s)"] = moving["t"] - t_up
            on = obs_ctl.wait_for(lambda m: math.hypot(m["x"] - x_stop, m["y"] - y_stop) > 0.3, 30, since=t_up)
            assert on is not None, f"did not walk on 0.3 m: last {obs_ctl.last()}\n{procs.logs()}"
            figures[f"{label}: 0.3 m further after restore (s)"] = on["t"] - t_up
            # The planner's path bends around the posts: over 0.3 m it may run across the goal's
            # direction (CI: 0.3 m walked with the distance 0.01 m longer), so progress is measured
            # over a longer stretch.
            closer = obs_ctl.wait_for(lambda m: dist_to_goal(m) < dist_to_goal(stopped) - 0.3, 40, since=t_up)
            assert closer is not None, f"did not come 0.3 m closer to the goal: last {obs_ctl.last()}\n{procs.logs()}"
            figures[f"{label}: 0.3 m closer to the goal after restore (s)"] = closer["t"] - t_up
            assert obs_router.wait_for(lambda m: True, 10, since=t_up) is not None, "states cross the restored link"
            return closer

        # 2. Cut the controller's link: it stops by itself; the link comes back: it walks on.
        # Shorter than Zenoh's lease (10 s): the TCP connection survives.
        cut("short cut", 0.0)
        # 3. Longer than the lease: both ends close the session; the controller reconnects.
        walked_on = cut("long cut", LEASE + 2.0)

        # The robot, paced to the wall clock, runs behind it where the machine is short of CPU
        # (its summary's real_time_factor): it has lived through both cuts once its own time is
        # past the walk-on after the long one, whatever the wall clock says.
        t_robot = time.monotonic()
        caught_up = wait_until(lambda: (obs_ctl.robot_time() or -math.inf) >= walked_on["ct"], ROBOT_CATCH_UP)
        figures["robot behind the controller after the long cut (s)"] = time.monotonic() - t_robot
        assert caught_up, f"the robot's time {obs_ctl.robot_time()} s, the walk-on's {walked_on['ct']:.2f} s\n{procs.logs()}"

        # Orderly shutdown: the recorder writes its summary on SIGTERM.
        for p in (planner, ctl, rec, robot):
            assert p.running(), procs.logs()
        assert robot.stop() == 0, robot.tail()
        assert planner.stop() == 0, planner.tail()
        assert ctl.stop() == 0, ctl.tail()
        time.sleep(0.3)
        assert rec.stop() == 0, rec.tail()
        figures["test duration (s)"] = time.monotonic() - t_test
    finally:
        lift()
        procs.stop_all()
        print("figures:", json.dumps({k: round(v, 3) for k, v in figures.items()}, indent=1))

    # The robot: its summary line (on SIGTERM).
    summary = json.loads(robot.stdout().strip().splitlines()[-1])
    print("robot:", summary)
    assert not summary["fallen"] and summary["limp_steps"] == 0, summary
    # Paced to the wall clock: 0.73-1.0 on an idle 2-core machine. Slower than 0.3, it would not
    # be standing in for a robot at all.
    assert summary["wall_time"] > 25.0 and summary["real_time_factor"] >= 0.3, summary
    assert summary["cop_in_sole_fraction"] >= 0.99 and summary["cop_vs_zmp_rms"] < 0.015, summary

    # The recording.
    channels, messages = read_mcap(mcap_path)
    expected = {"state": "robot_state", "plan/footsteps": "footstep_plan", "plan/waypoints": "waypoints", "map/obstacles": "obstacle_map"}
    for suffix, schema in expected.items():
        key = f"{ROBOT_KEY}/{suffix}"
        assert key in channels, (key, sorted(channels))
        assert channels[key] == (schema, "jsonschema", "json"), (key, channels[key])
        assert any(t == key for t, _, _ in messages), f"no message on {key}"
    states = [(lt, m) for t, lt, m in messages if t == f"{ROBOT_KEY}/state"]
    seqs = [m["header"]["seq"] for _, m in states]
    assert seqs == sorted(seqs), "states recorded in order"
    times = sorted(lt for lt, _ in states)
    gap = max(b - a for a, b in zip(times, times[1:])) * 1e-9
    print(f"recording: {len(messages)} messages, {len(states)} states, largest state gap {gap:.2f} s (the cut)")
    assert gap > LEASE, "the recorder, across the router, saw the long cut"
