"""The robot on its own machine, its link cut: network namespaces as in ``test_multimachine.py``
(a Zenoh router's "machine", the controller, the planner and the MuJoCo robot each on their own,
joined to the router's by veth pairs; multicast scouting off everywhere).

The robot (``footfall-sim robot``, real time) walks towards the planner's goal from the
controller's joint references (``controller run --filter --robot-timeout``). Its link is cut
mid-walk:

* the robot, its references gone, halts on its own (a capturing step, then standing:
  ``sim/footfall_sim/halt.py``) and does not fall;
* the controller, the robot's measured state gone, stops within the robot timeout and its stopping
  steps, its feet now some way ahead of the robot's.

The link comes back: the controller, standing, takes the robot's soles and CoM as its new stance
(``Controller::resynchronise``); the robot takes the references again once their soles agree with
where it stands, and both walk on towards the goal.

The nodes are Zenoh clients of the router (two peers behind a router do not reach each other
through it: peers are meant to connect directly). An observer on the router's machine sees the
controller throughout and the robot while its link is up; the robot's log and its final summary
tell what it did meanwhile. Needs root and iproute2.
"""

from __future__ import annotations

import json
import math
import time

import pytest

from mm_net import star_of
from mm_procs import PYTHON, REPO, Observer, Procs, bound, ensure_binaries, settled, wait_until
from mm_procs import dist_to_goal as to_goal

OVERALL = 300.0  # s, the whole test
ROBOT_TIMEOUT = 0.3  # s
COMMAND_TIMEOUT = 0.75  # s
STOP_ALLOWANCE = 6 * 0.8 + 2.0  # s: at most six 0.8 s stopping steps, and real-time slack
DOWN = 8.0  # s the robot's link stays down at least (both ends stand still well before)
# s of wall time for the robot to halt after the cut: it first walks the references it has received
# and not yet simulated, seconds of them where the machine is short of CPU (its real-time factor)
HALT_WAIT = 90.0
HERE = REPO / "tests" / "system"


@pytest.fixture
def star():
    yield from star_of(["controller", "robot", "planner"])


def test_robot_link_cut_halts_the_robot_stops_the_controller_and_both_walk_on(star, tmp_path):
    controller_bin, _ = ensure_binaries()
    procs = Procs(tmp_path)
    ctl_h, robot_h, plan_h = (star.hosts[r] for r in ("controller", "robot", "planner"))
    lift = bound(OVERALL, "test_multimachine_robot")
    figures: dict[str, float] = {}
    try:
        router = procs.start("router", star.exec(star.router_ns, PYTHON, HERE / "mm_router.py", REPO / "config/zenoh/router.json5"))
        assert wait_until(lambda: "ready" in router.stdout() or not router.running(), 20), procs.logs()
        ctl = procs.start("controller", star.exec(
            ctl_h.ns, controller_bin, "run", "--config", REPO / "config/hrp2.toml",
            "--mode", "client", "--connect", f"tcp/{ctl_h.router_addr}:7447", "--no-multicast-scouting", "--command-timeout", COMMAND_TIMEOUT, "--filter", "--robot-timeout", ROBOT_TIMEOUT,
        ))
        assert wait_until(lambda: "liveliness" in ctl.stderr() or not ctl.running(), 20), procs.logs()
        obs = Observer(procs.start("observer", star.exec(
            star.router_ns, PYTHON, HERE / "mm_observer.py", "--connect", "tcp/127.0.0.1:7447", "--measured"), stdout_pipe=True))
        assert obs.connected.wait(20), procs.logs()
        robot = procs.start("robot", star.exec(
            robot_h.ns, PYTHON, "-m", "footfall_sim.cli", "robot", "--mode", "client",
            "--connect", f"tcp/{robot_h.router_addr}:7447"))
        assert wait_until(lambda: "footfall-sim robot:" in robot.stderr() or not robot.running(), 30), procs.logs()
        planner = procs.start("planner", star.exec(
            plan_h.ns, PYTHON, "-m", "footfall_planner", "--map", REPO / "config/maps/default.toml", "--map-goal",
            "--seed", "1", "--publish-period", 0.25, "--mode", "client", "--connect", f"tcp/{plan_h.router_addr}:7447",
            "--no-multicast-scouting",
        ))

        # 1. The robot walks towards the goal.
        first = obs.wait_measured(lambda m: True, 60)
        assert first is not None, f"no measured state on the router's machine\n{procs.logs()}"
        walked = obs.wait_measured(lambda m: to_goal(m) < to_goal(first) - 0.4, 90)
        assert walked is not None, f"the robot did not walk 0.4 m towards the goal\n{procs.logs()}"
        assert not walked["halted"] and not walked["fallen"], walked

        # How far the robot's simulated time is behind the controller's, as the router's machine
        # sees both (a robot short of CPU runs behind the wall clock, on buffered references).
        states, meas = obs.snapshot(walked["t"] - 2.0), obs.measured_since(walked["t"] - 2.0)
        behind = [next(st["ct"] for st in states if st["t"] >= m["t"]) - m["measured_t"] for m in meas
                  if any(st["t"] >= m["t"] for st in states)]
        figures["robot behind the controller before the cut (s)"] = sorted(behind)[len(behind) // 2] if behind else math.nan

        # 2. Its link cut: it halts on its own; the controller stops.
        star.link("robot", up=False)
        t_cut = time.monotonic()
        assert wait_until(lambda: "halting" in robot.stderr(), HALT_WAIT, step=0.01), robot.tail()
        t_halt = time.monotonic()
        figures["robot halting after the cut (s)"] = t_halt - t_cut
        assert wait_until(lambda: "no measured state from the robot" in ctl.stderr(), ROBOT_TIMEOUT + 5, step=0.01), procs.logs()
        figures["controller: robot lost after the cut (s)"] = time.monotonic() - t_cut
        stopped = settled(obs, t_cut, STOP_ALLOWANCE + 5)
        assert stopped is not None, f"the controller did not stop: last {obs.last()}\n{procs.logs()}"
        figures["controller: feet at rest after the cut (s)"] = stopped["t"] - t_cut
        # Down for DOWN s, and until the halt is over (its step and settling: at most 2.1 s of the
        # robot's time, more of the wall clock's on a robot behind).
        assert wait_until(lambda: "halted, standing" in robot.stderr(), HALT_WAIT, step=0.05), robot.tail()
        figures["robot standing after the halt (s)"] = time.monotonic() - t_halt
        time.sleep(max(0.0, DOWN - (time.monotonic() - t_cut)))
        assert not obs.measured_since(t_cut + 0.5), "measured states crossed the cut link"
        assert robot.running() and "fell" not in robot.stderr(), robot.tail()

        # 3. The link back: the robot still stands where it halted; the controller takes that
        # stance, the robot takes its references again, both walk on.
        star.link("robot", up=True)
        t_up = time.monotonic()
        # Samples in flight at the cut arrive first: the first one measured once standing.
        stood = float(robot.stderr().split("halted, standing at t = ")[1].split(" s")[0])
        back = obs.wait_measured(lambda m: m["measured_t"] >= stood, 30, since=t_up)
        assert back is not None, f"no measured state after the restore\n{procs.logs()}"
        assert back["halted"] and not back["fallen"] and back["base_z"] > 0.5, back
        assert math.hypot(back["vx"], back["vy"]) < 0.02, f"the halted robot stands still: {back}"
        feet = stopped["feet"]
        figures["controller's feet ahead of the halted robot (m)"] = math.hypot(
            0.5 * (feet[0] + feet[3]) - back["x"], 0.5 * (feet[1] + feet[4]) - back["y"])
        assert wait_until(lambda: "new stance from its soles" in ctl.stderr(), 30), procs.logs()
        figures["controller: new stance after restore (s)"] = time.monotonic() - t_up
        assert wait_until(lambda: "following them again" in robot.stderr(), 30), procs.logs()
        figures["robot: following the references again after restore (s)"] = time.monotonic() - t_up
        on = obs.wait_measured(lambda m: to_goal(m) < to_goal(back) - 0.3, 60, since=t_up)
        assert on is not None, f"the robot did not walk 0.3 m closer to the goal: {obs.measured_since(t_up)[-1:]}\n{procs.logs()}"
        figures["robot: 0.3 m closer to the goal after restore (s)"] = on["t"] - t_up
        after = obs.measured_since(t_up)
        assert not any(m["fallen"] for m in after) and min(m["base_z"] for m in after) > 0.5
        assert not on["halted"], on

        for p in (planner, ctl, robot):
            assert p.running(), procs.logs()
        assert robot.stop() == 0, robot.tail()
        assert planner.stop() == 0, planner.tail()
        assert ctl.stop() == 0, ctl.tail()
    finally:
        lift()
        procs.stop_all()
        print("figures:", json.dumps({k: round(v, 3) for k, v in figures.items()}, indent=1))

    summary = json.loads(robot.stdout().strip().splitlines()[-1])
    print("robot:", {k: summary[k] for k in ("sim_time", "fallen", "halts", "resumed_at", "refused_references",
                                             "real_time_factor", "cop_in_sole_fraction")})
    assert not summary["fallen"] and summary["limp_steps"] == 0, summary
    assert len(summary["halts"]) >= 1 and len(summary["resumed_at"]) >= 1, summary
    assert summary["cop_in_sole_fraction"] >= 0.99, summary
    assert "new stances from the robot 1," in ctl.stdout(), ctl.stdout()
