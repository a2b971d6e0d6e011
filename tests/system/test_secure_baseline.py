"""The control of test_secure_multimachine.py: the same topology with the plain profile
(config/zenoh/router.json5, every node a TCP client of the router, no access control). The
attacker's map, goal and velocity commands, without any certificate, reach the robot: it takes the
map (counted, as the map lies over its feet) and walks. So the secure test's observation can see
an attack getting through, and what stops the attacks there is the profile. Needs root and
iproute2."""

from __future__ import annotations

import time

import pytest

from mm_net import star_of
from mm_procs import PYTHON, REPO, Procs, bound, ensure_binaries, wait_until
from mm_secure import HERE, Watch, goal_ahead, map_on_feet, outcome, put_report, puts, velocity

PORT = 7447
OVERALL = 120.0


@pytest.fixture
def star():
    yield from star_of(["controller", "attacker"])


def test_without_the_profile_an_unauthenticated_program_drives_the_robot(star, tmp_path):
    controller_bin, _ = ensure_binaries()
    procs = Procs(tmp_path)
    ctl_h, att_h = star.hosts["controller"], star.hosts["attacker"]
    lift = bound(OVERALL, "test_secure_baseline")
    try:
        router = procs.start("router", star.exec(star.router_ns, PYTHON, HERE / "mm_router.py", REPO / "config/zenoh/router.json5"))
        assert wait_until(lambda: "ready" in router.stdout() or not router.running(), 20), procs.logs()
        ctl = procs.start("controller", star.exec(
            ctl_h.ns, controller_bin, "run", "--mode", "client",
            "--connect", f"tcp/{ctl_h.router_addr}:{PORT}", "--no-multicast-scouting", "--command-timeout", 0.75,
        ))
        assert wait_until(lambda: "liveliness" in ctl.stderr() or not ctl.running(), 20), procs.logs()
        watch = Watch(procs.start("observer", star.exec(
            ctl_h.ns, PYTHON, HERE / "mm_observer.py", "--connect", f"tcp/{ctl_h.router_addr}:{PORT}", "--diagnostics",
            "--every", "2"), stdout_pipe=True))
        assert watch.connected.wait(20), procs.logs()
        rest = watch.wait_rest(20)
        assert rest is not None, f"not at rest: {watch.last()}\n{procs.logs()}"

        def attack(name: str, **messages) -> dict:
            t0 = time.monotonic()
            p = procs.start(name, star.exec(att_h.ns, PYTHON, HERE / "mm_put.py", "--mode", "client",
                                            "--connect", f"tcp/{att_h.router_addr}:{PORT}", "--duration", 1.0, *puts(**messages)))
            p.wait(30)
            report = put_report(p)
            assert report["routers"] == 1, (report, p.tail())
            return outcome(watch, rest, t0, settle=0.5)

        seen = attack("map", **{"map/obstacles": map_on_feet(rest)})
        print("plain profile, a map from a program without a certificate:", seen)
        assert seen["rejected_new"] and not seen["moved"], seen
        seen = attack("goal", goal=goal_ahead(rest))
        print("plain profile, a goal:", seen)
        assert seen["moved"], seen
        rest = watch.wait_rest(15)
        assert rest is not None, f"not at rest after the goal: {watch.last()}"
        seen = attack("velocity", **{"cmd/velocity": velocity(0.25)})
        print("plain profile, velocity commands:", seen)
        assert seen["moved"], seen
        assert ctl.running()
    finally:
        lift()
        procs.stop_all()
