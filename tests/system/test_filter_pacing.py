"""With the dynamic filter online (``controller run --filter``, real time) an iteration plans a
whole 0.1 s NMPC sample and filters it, which takes milliseconds to tens of milliseconds; the
robot's joint references must still come at their 5 ms pace, not in a burst once the iteration is
done, and the iteration's own deadline is the first of its samples (``--output-delay-ms``), so
the diagnostics count no miss where none is.

Judged at a subscriber on loopback: each ``joints`` message's arrival time less its stamp, against
the median of that offset. A late burst shows as the first samples of every period arriving
behind the median by about the iteration's time."""

from __future__ import annotations

import statistics
import threading
import time

from footfall_client import header

LATE = 0.010  # s behind the median offset: more than two 5 ms samples
# On a shared 2-core CI machine, a few samples in a hundred come late anyway (seen: 5.2 %, at the
# places in the period where the next iteration computes). A burst shows in the first samples'
# median lateness (below) rather than here.
LATE_FRACTION = 0.10
FIRST_LATE = 0.0025  # s: the first sample of an iteration, the one a burst delays the most
FIRST = 1  # its place in the period: an iteration at t plans the samples t + 5 ms ... t + 100 ms
WALK = 6.0  # s of walking, after the first state


def test_joint_references_keep_their_pace_and_no_deadline_is_missed(start_controller, connect):
    ctl = start_controller("--filter")
    client = connect(ctl, "joints", "diagnostics", "state")
    client.wait_matching("cmd/velocity")
    quit_ = threading.Event()

    def teleop():
        seq = 0
        while not quit_.is_set():
            seq += 1
            client.put("cmd/velocity", {"header": header(seq, frame="base"), "vx": 0.2, "vy": 0.0, "wz": 0.0})
            time.sleep(0.1)

    th = threading.Thread(target=teleop, daemon=True)
    th.start()
    try:
        assert client["state"].wait_for(lambda m: m["mode"] == "walking", 15.0) is not None, ctl.stderr()
        start = client["joints"].count()
        time.sleep(WALK)
    finally:
        quit_.set()
        th.join()
    with client["joints"].lock:
        got = client["joints"].items[start:]
    assert len(got) > 0.8 * WALK / 0.005, (len(got), ctl.stderr())
    stamps = [m["t"] for _, m in got]
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert all(abs(s - 0.005) < 1e-6 for s in steps), "one reference per 5 ms sample, none missing or repeated"
    offsets = [t - m["t"] for t, m in got]
    median = statistics.median(offsets)
    late = [o - median for o in offsets if o - median > LATE]
    worst = max(o - median for o in offsets)
    # By place in the 0.1 s period: a burst makes the first samples of every period late.
    by_phase = [statistics.median(o - median for o, (_, m) in zip(offsets, got) if round(m["t"] / 0.005) % 20 == k)
                for k in range(20)]
    print(f"{len(got)} joint references: {len(late)} more than {LATE * 1e3:.0f} ms behind the median offset, "
          f"worst {worst * 1e3:.1f} ms; median lateness by place in the period (ms): "
          + " ".join(f"{v * 1e3:.1f}" for v in by_phase))
    # A burst: the iteration's first sample goes out when it is done, its whole time late (6 ms
    # on an idle machine with `--output-delay-ms 0`), and the next ones with it. Machine noise
    # shows elsewhere in the period, seen up to 4.8 ms in CI.
    assert by_phase[FIRST] < FIRST_LATE and max(by_phase) < LATE, by_phase
    assert len(late) <= LATE_FRACTION * len(got), f"{len(late)} of {len(got)} late, worst {worst * 1e3:.1f} ms"
    diag = client["diagnostics"].last()
    print(f"deadline misses {diag['deadline_misses']} of {diag['iterations']} iterations")
    assert diag["deadline_misses"] == 0, diag
