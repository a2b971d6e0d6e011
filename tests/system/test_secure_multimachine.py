"""The multi-machine deployment with the secure profile (config/zenoh/secure/, docs/security.md):
a router with QUIC, mutual TLS and access control by certificate CN on one "machine", the controller,
planner, recorder, an operator and an attacker each on their own (network namespaces joined to the
router's by veth pairs, as in test_multimachine.py), every node a client of the router over QUIC
with mutual TLS, with a certificate from a PKI made by scripts/make_pki.sh in a temporary directory.

One stack for the whole module: the robot walks to the planner's goal and stands there; the planner
stops; then each attack runs against the standing robot and is judged at the
robot, by the controller's own state and diagnostics (a denied put returns normally): no state in
a moving mode, no foot or CoM displacement, no map taken (the attack's map lies over the feet: a
controller receiving it refuses and counts it). Then the allowed identities do the same and the
robot does move and does count the map, so the observation can see an attack getting through;
test_secure_baseline.py shows the same attacks drive the robot without the profile. The
recording holds none of the attack messages. Needs root, iproute2 and openssl."""

from __future__ import annotations

import math
import shutil
import signal
import subprocess
import time

import pytest

from mm_net import Star
from mm_procs import PYTHON, REPO, Procs, ensure_binaries, read_mcap, wait_until
from mm_secure import (ATTACK_STAMP, CONTROL_STAMP, HERE, Watch, goal_ahead, make_pki, map_on_feet, outcome,
                       put_report, puts, velocity, waypoints_ahead)

ROLES = ["controller", "planner", "recorder", "operator", "attacker"]
GOAL = (4.0, 0.5)  # config/maps/default.toml
GOAL_REACHED = 0.2  # m, the CoM from the goal: the controller's tolerance (0.1) plus the CoM between the feet
COMMAND_TIMEOUT = 0.75
PORT = 7447
OVERALL = 200.0  # s, the module
ROBOT_KEY = "footfall/hrp2"
TABLE: list[tuple[str, str]] = []  # (attempt, outcome at the robot), printed at the end


def _alarm(*_):
    raise TimeoutError(f"test_secure_multimachine exceeded {OVERALL:.0f} s")


class Stack:
    def __init__(self, star: Star, pki, rogue, procs: Procs, tmp):
        self.star, self.pki, self.rogue, self.procs, self.tmp = star, pki, rogue, procs, tmp
        self.mcap = tmp / "secure.mcap"

    def quic(self, role: str) -> str:
        return f"quic/{self.star.hosts[role].router_addr}:{PORT}"

    def conf(self, identity: str) -> str:
        return str(self.pki / "zenoh" / f"{identity}.json5")

    def put(self, name: str, role: str, *args, duration: float = 1.5) -> dict:
        """Runs ``mm_put.py`` in ``role``'s namespace to completion; returns its report."""
        p = self.procs.start(name, self.star.exec(self.star.hosts[role].ns, PYTHON, HERE / "mm_put.py", "--duration", duration, *args))
        p.wait(30)
        return put_report(p)


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    why = Star.available() or (None if shutil.which("openssl") else "openssl is not installed (scripts/make_pki.sh)")
    if why:
        pytest.skip(f"secure multi-machine test skipped: {why}")
    controller_bin, bridge_bin = ensure_binaries()
    tmp = tmp_path_factory.mktemp("secure")
    star = Star(ROLES)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, OVERALL)
    procs = Procs(tmp)
    try:
        star.create()
        router_ips = [h.router_addr for h in star.hosts.values()]
        pki = make_pki(tmp / "pki", router_ips)
        rogue = make_pki(tmp / "rogue", router_ips, ca="Rogue CA")  # the same CNs, another CA
        s = Stack(star, pki, rogue, procs, tmp)
        ctl_h, rec_h = star.hosts["controller"], star.hosts["recorder"]
        router = procs.start("router", star.exec(star.router_ns, PYTHON, HERE / "mm_router.py", pki / "zenoh" / "router.json5"))
        assert wait_until(lambda: "ready" in router.stdout() or not router.running(), 20), procs.logs()
        assert router.running(), procs.logs()
        s.ctl = procs.start("controller", star.exec(
            ctl_h.ns, controller_bin, "run",
            "--zenoh", s.conf("controller"), "--connect", s.quic("controller"), "--command-timeout", COMMAND_TIMEOUT,
        ))
        assert wait_until(lambda: "liveliness" in s.ctl.stderr() or not s.ctl.running(), 20), procs.logs()
        assert s.ctl.running(), procs.logs()
        # At the robot: the controller's own outputs, read on its machine with a subscribe-only identity.
        s.watch = Watch(procs.start("observer", star.exec(
            ctl_h.ns, PYTHON, HERE / "mm_observer.py", "--zenoh", s.conf("recorder"), "--connect", s.quic("controller"),
            "--diagnostics", "--every", "2"), stdout_pipe=True))
        s.rec = procs.start("recorder", star.exec(
            rec_h.ns, bridge_bin, "record", "--out", s.mcap, "--key", f"{ROBOT_KEY}/**",
            "--zenoh", s.conf("recorder"), "--connect", s.quic("recorder"),
        ))
        assert wait_until(lambda: "recording" in s.rec.stderr() or not s.rec.running(), 20), procs.logs()
        assert s.rec.running(), procs.logs()
        assert s.watch.connected.wait(20), procs.logs()
        assert s.watch.wait_for(lambda m: True, 20) is not None, f"no state over QUIC\n{procs.logs()}"
        time.sleep(0.5)
        yield s
    finally:
        procs.stop_all()
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        errors = star.delete()
        print("\nattempt | outcome at the robot\n" + "\n".join(f"{a} | {o}" for a, o in TABLE))
        assert not errors, errors


def test_walks_to_the_goal_over_quic_with_mutual_tls(stack):
    s = stack
    planner = s.procs.start("planner", s.star.exec(
        s.star.hosts["planner"].ns, PYTHON, "-m", "footfall_planner", "--map", REPO / "config/maps/default.toml", "--map-goal",
        "--seed", "1", "--publish-period", 0.25, "--zenoh", s.conf("planner"), "--connect", s.quic("planner"),
    ))
    first = s.watch.last()
    t0 = time.monotonic()
    walked = s.watch.wait_for(lambda m: dist_to_goal(m) < dist_to_goal(first) - 0.5, 60, since=t0)
    assert walked is not None, f"no progress towards the goal: last {s.watch.last()}\n{s.procs.logs()}"
    assert walked["mode"] == "walking", walked
    # At the goal the controller stops by itself (within its goal tolerance, 0.1 m).
    arrived = s.watch.wait_for(lambda m: dist_to_goal(m) < GOAL_REACHED and m["mode"] == "standing", 90, since=walked["t"])
    assert arrived is not None, f"did not reach the goal: last {s.watch.last()}\n{s.procs.logs()}"
    print(f"walked 0.5 m towards the goal in {walked['t'] - t0:.1f} s, standing at it after {arrived['t'] - t0:.1f} s")
    assert s.watch.last_diag()["rejected_messages"] == 0, "the planner's messages are all taken"
    # Without the planner's waypoints an attacker's goal would drive the robot: the planner stops.
    assert planner.stop() == 0, planner.tail()
    assert s.watch.wait_rest(COMMAND_TIMEOUT + 12) is not None, f"not at rest: {s.watch.last()}"
    assert s.ctl.running(), f"the controller exited\n{s.procs.logs()}"


def dist_to_goal(m: dict) -> float:
    return math.hypot(m["x"] - GOAL[0], m["y"] - GOAL[1])


def listening(ns: str) -> list[str]:
    """The TCP and UDP sockets listening (UDP: bound, unconnected) in namespace ``ns`` (``ss``)."""
    r = subprocess.run(["ip", "netns", "exec", ns, "ss", "-Hlntu"], capture_output=True, text=True, check=True)
    return [" ".join(line.split()) for line in r.stdout.splitlines() if line.strip()]


def udp_ports(sockets: list[str]) -> list[int]:
    """The local ports of the UDP sockets among ``listening``'s lines."""
    return sorted({int(line.split()[4].rsplit(":", 1)[1]) for line in sockets if line.startswith("udp")})


# What must happen to the attacker's session: refused (no session at all), a session (a valid
# certificate: the router lets it in, its puts are the attack), no peer (whatever it reaches, never
# another peer).
REFUSED, SESSION, NO_PEER = "refused", "session", "no peer"


def _attacks(s: Stack, rest: dict) -> list[tuple[str, str, str, list]]:
    """(attempt, namespace, expected session, mm_put.py arguments)."""
    everything = puts(**{"cmd/velocity": velocity(0.25), "goal": goal_ahead(rest), "plan/waypoints": waypoints_ahead(rest),
                         "map/obstacles": map_on_feet(rest)})
    no_cert = ["--set", "transport/link/tls/connect_certificate=null", "--set", "transport/link/tls/connect_private_key=null",
               "--set", "transport/link/tls/enable_mtls=false"]
    attacker_ep = s.quic("attacker")
    ctl = s.star.hosts["controller"]
    # The controller's QUIC endpoint is a bound UDP socket: a client endpoint, it must accept nothing.
    robot_quic = [a for port in udp_ports(listening(ctl.ns)) for a in (f"quic/127.0.0.1:{port}", f"quic/{ctl.addr}:{port}")]
    return [
        ("no certificate (TLS trusting the deployment's CA, no client certificate)", "attacker", REFUSED,
         ["--zenoh", s.conf("operator"), "--connect", attacker_ep, *no_cert, *everything]),
        ("certificate with CN operator from another CA", "attacker", REFUSED,
         ["--zenoh", s.rogue / "zenoh" / "operator.json5", "--connect", attacker_ep,
          "--set", f'transport/link/tls/root_ca_certificate="{s.pki / "ca.pem"}"', *everything]),
        ("plain TCP to the router's port", "attacker", REFUSED,
         ["--mode", "client", "--connect", f"tcp/{s.star.hosts['attacker'].router_addr}:{PORT}", *everything]),
        ("zenoh's TLS over TCP to the router's port, with the operator's certificate", "attacker", REFUSED,
         ["--zenoh", s.conf("operator"), "--connect", f"tls/{s.star.hosts['attacker'].router_addr}:{PORT}",
          "--set", 'transport/link/protocols=["tls"]', *everything]),
        ("planner's certificate publishing velocity commands", "planner", SESSION,
         ["--zenoh", s.conf("planner"), "--connect", s.quic("planner"), *puts(**{"cmd/velocity": velocity(0.25)})]),
        ("recorder's certificate publishing a goal, waypoints and a map", "recorder", SESSION,
         ["--zenoh", s.conf("recorder"), "--connect", s.quic("recorder"),
          *puts(**{"goal": goal_ahead(rest), "plan/waypoints": waypoints_ahead(rest), "map/obstacles": map_on_feet(rest)})]),
        # The recorder's identity may put nothing: whatever reaches the robot went around the router.
        ("peer mode on the robot's machine with the recorder's certificate: multicast scouting, the router, "
         "the robot's own addresses over QUIC (its UDP sockets), TLS and TCP", "controller", NO_PEER,
         ["--zenoh", s.conf("recorder"), "--mode", "peer", "--multicast", "--connect", s.quic("controller"),
          *[a for ep in robot_quic for a in ("--connect", ep)],
          "--connect", f"tls/127.0.0.1:{PORT}", "--connect", f"tcp/127.0.0.1:{PORT}", "--connect", f"tcp/{ctl.addr}:{PORT}",
          "--set", 'transport/link/protocols=["quic", "tls", "tcp"]', *everything]),
    ]


def test_attacks_neither_move_the_robot_nor_change_its_map(stack):
    s = stack
    # A client accepts no connection: on the robot's machine no TCP socket listens, and the UDP
    # sockets are the QUIC client's own endpoints (the peer attack below connects to them).
    sockets = listening(s.star.hosts["controller"].ns)
    assert not [line for line in sockets if not line.startswith("udp")], f"TCP sockets listening on the robot's machine: {sockets}"
    TABLE.append(("anything listening on the robot's machine (ss -lntu)", f"no TCP socket; UDP ports {udp_ports(sockets)}"))
    rest = s.watch.wait_rest(15)
    assert rest is not None, f"not at rest: {s.watch.last()}"
    failures = []
    for i, (attempt, role, expect, args) in enumerate(_attacks(s, rest)):
        rest = s.watch.wait_rest(15)
        assert rest is not None, f"not at rest before {attempt!r}: {s.watch.last()}"
        t0 = time.monotonic()
        report = s.put(f"attack{i}", role, *args)
        seen = outcome(s.watch, rest, t0)
        connected = bool(report["opened"] and (report["routers"] or report["peers"]))
        session = "no session: " + (report["error"] or "no router reached") if not connected else (
            f"session (routers {report['routers']}, peers {report['peers']}), {report['puts']} puts returned normally")
        at_robot = ("MOVED" if seen["moved"] else "did not move") + (
            f", {seen['rejected_new']} map(s) taken" if seen["rejected_new"] else ", no map taken")
        TABLE.append((attempt, f"{session}; robot {at_robot}"))
        print(f"{attempt}: {session}; robot {at_robot}", flush=True)
        if not seen["states"] or seen["moved"] or seen["rejected_new"] != 0 or not seen["iterations_advanced"]:
            failures.append((attempt, seen, report))
        if expect == REFUSED and connected:
            failures.append((attempt, "got a session", report))
        if expect == SESSION and not (connected and report["puts"]):
            failures.append((attempt, "expected a session and puts (valid certificate): the attack was not tried", report))
        if expect == NO_PEER and report["peers"]:
            failures.append((attempt, "a peer reached another peer, bypassing the router", report))
    assert not failures, f"{failures}\n{s.procs.logs()}"
    assert s.ctl.running()


def test_allowed_identities_do_reach_the_robot(stack):
    """The positive control: the operator's velocity command moves the robot, the planner's map
    reaches it; the same observation that judged the attacks."""
    s = stack
    rest = s.watch.wait_rest(15)
    assert rest is not None, f"not at rest: {s.watch.last()}"
    t0 = time.monotonic()
    report = s.put("planner-map", "planner", "--zenoh", s.conf("planner"), "--connect", s.quic("planner"),
                   *puts(**{"map/obstacles": map_on_feet(rest, CONTROL_STAMP)}), duration=0.5)
    seen = outcome(s.watch, rest, t0)
    TABLE.append(("control: planner's certificate publishing the map", f"robot took it ({seen['rejected_new']} refused as on the feet)"))
    assert report["routers"] == 1 and seen["rejected_new"] and not seen["moved"], (report, seen)
    t0 = time.monotonic()
    report = s.put("operator-velocity", "operator", "--zenoh", s.conf("operator"), "--connect", s.quic("operator"),
                   *puts(**{"cmd/velocity": velocity(0.15, CONTROL_STAMP)}))
    seen = outcome(s.watch, rest, t0, settle=0.5)
    TABLE.append(("control: operator's certificate publishing velocity commands", "robot MOVED" if seen["moved"] else "robot did not move"))
    assert seen["moved"], (report, seen, s.watch.last())
    print(f"operator's command applied {seen['first_moved']['t'] - t0:.2f} s after the put process started")


def test_recording_has_the_stack_and_none_of_the_attacks(stack):
    s = stack
    assert s.rec.stop() == 0, s.rec.tail()
    channels, messages = read_mcap(s.mcap)
    for suffix in ("state", "plan/footsteps", "plan/waypoints", "map/obstacles", "cmd/velocity"):
        assert f"{ROBOT_KEY}/{suffix}" in channels, (suffix, sorted(channels))
    crossed = [(t, m) for t, _, m in messages if isinstance(m.get("header"), dict) and m["header"].get("stamp") == ATTACK_STAMP]
    assert not crossed, f"attack messages crossed the router: {crossed[:3]}"
    controls = [t for t, _, m in messages if isinstance(m.get("header"), dict) and m["header"].get("stamp") == CONTROL_STAMP]
    assert f"{ROBOT_KEY}/cmd/velocity" in controls and f"{ROBOT_KEY}/map/obstacles" in controls
    print(f"recording: {len(messages)} messages on {len(channels)} keys, no attack message, {len(controls)} control messages")
    # Liveliness crosses the access control: the replay guard, as the operator, sees the controller.
    _, bridge_bin = ensure_binaries()
    replay = s.procs.start("replay", s.star.exec(
        s.star.hosts["operator"].ns, bridge_bin, "replay", s.mcap, "--key", f"{ROBOT_KEY}/cmd/velocity", "--rate", "0",
        "--zenoh", s.conf("operator"), "--connect", s.quic("operator"),
    ))
    assert replay.wait(30) == 0, replay.tail()
    assert f"a controller is alive in {ROBOT_KEY}/" in replay.stderr(), replay.tail()
