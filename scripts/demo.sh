#!/usr/bin/env bash
# One-command Footfall demo on loopback: recorder, controller node, planner on the default map and
# the simulated HRP-2 (MuJoCo, footfall-sim robot) walking the controller's whole-body references;
# waits until the robot stands at the goal, stops everything cleanly, prints a summary and writes
# out/demo/{walk.png,summary.json,demo.mcap,*.log}.
#
#   scripts/demo.sh [--map config/maps/default.toml] [--timeout 180] [--out out/demo] [--no-robot]
#
# With the robot the controller runs in lockstep with the simulator's clock (paced to the wall
# clock) and runs the dynamic filter (`controller run --lockstep --filter`); --no-robot runs the
# controller alone in real time.
#
# Environment: CARGO_TARGET_DIR (default target, the one tests/run_all.sh builds), FOOTFALL_DEMO_PORT (default 17680: the
# controller listens there, the planner on the next port), FOOTFALL_SEED (planner seed, 1),
# FOOTFALL_BIN_DIR (take controller and bridge from there instead of building them).
set -euo pipefail

cd "$(dirname "$0")/.."
MAP=config/maps/default.toml
TIMEOUT=180
OUT=out/demo
ROBOT=1
while [ $# -gt 0 ]; do
    case "$1" in
        --map) MAP=$2; shift 2 ;;
        --timeout) TIMEOUT=$2; shift 2 ;;
        --out) OUT=$2; shift 2 ;;
        --no-robot) ROBOT=0; shift ;;
        *) echo "usage: $0 [--map FILE] [--timeout SECONDS] [--out DIR] [--no-robot]" >&2; exit 2 ;;
    esac
done
PORT_C=${FOOTFALL_DEMO_PORT:-17680}
PORT_P=$((PORT_C + 1))
EP_C=tcp/127.0.0.1:$PORT_C
EP_P=tcp/127.0.0.1:$PORT_P
ZENOH=(--mode peer --no-multicast-scouting)
SECONDS=0
mkdir -p "$OUT"
rm -f "$OUT"/demo.mcap "$OUT"/walk.png "$OUT"/summary.json "$OUT"/.ready

step() { printf '\n== %s\n' "$*"; }

step "Python environment (.venv)"
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
    .venv/bin/pip install -q -e planner mcap
fi
.venv/bin/python -c "import matplotlib" 2>/dev/null || .venv/bin/pip install -q matplotlib
if [ "$ROBOT" = 1 ] && ! .venv/bin/python -c "import footfall_sim, mujoco" 2>/dev/null; then
    .venv/bin/pip install -q "mujoco==4.1.0" -e sim
fi
PY=.venv/bin/python

export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
if [ -n "${FOOTFALL_BIN_DIR:-}" ]; then
    BIN=$FOOTFALL_BIN_DIR
    step "Binaries from $BIN (FOOTFALL_BIN_DIR, no build)"
else
    step "Release build (controller, bridge)"
    cargo build --release -p controller -p bridge
    BIN=$CARGO_TARGET_DIR/release
fi

PIDS=()
NAMES=()
start() { # name, command...
    local name=$1; shift
    "$@" >"$OUT/$name.log" 2>&1 &
    PIDS+=($!)
    NAMES+=("$name")
    echo "started $name (pid $!): $*"
}
stop_all() {
    local i
    for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
        local pid=${PIDS[$i]}
        if kill -0 "$pid" 2>/dev/null; then
            kill -TERM "$pid" 2>/dev/null || true
            for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            if kill -0 "$pid" 2>/dev/null; then
                echo "${NAMES[$i]} did not stop on SIGTERM, killing it" >&2
                kill -KILL "$pid" 2>/dev/null || true
            fi
            wait "$pid" 2>/dev/null && echo "stopped ${NAMES[$i]}" || echo "stopped ${NAMES[$i]} (exit status $?)"
        fi
    done
    PIDS=()
}
trap stop_all EXIT
trap 'exit 130' INT TERM

step "Processes on loopback (controller $EP_C, planner $EP_P, multicast scouting off)"
RECORD=0
if "$BIN/bridge" --help 2>/dev/null | grep -q '^ *record'; then
    RECORD=1
    # Records first so that it sees the whole run; connects to both listening nodes.
    start bridge "$BIN/bridge" record --out "$OUT/demo.mcap" --progress 0 "${ZENOH[@]}" --connect "$EP_C" --connect "$EP_P"
else
    echo "bridge record is not available: no MCAP file"
fi
# The robot starts where the map says (default: the origin, facing +x).
read -r SX SY SYAW < <("$PY" -c 'import sys, tomllib; s = tomllib.load(open(sys.argv[1], "rb")).get("start", {}); print(s.get("x", 0.0), s.get("y", 0.0), s.get("yaw", 0.0))' "$MAP")
if [ "$ROBOT" = 1 ]; then
    start controller "$BIN/controller" run "${ZENOH[@]}" --listen "$EP_C" --start "$SX" "$SY" "$SYAW" --lockstep --filter
    # Sets its initial state from the first reference; publishes the clock the controller steps on,
    # a tick early so that the controller computes while the robot simulates.
    start robot .venv/bin/footfall-sim robot --connect "$EP_C" --lockstep --publish-clock --clock-lead
else
    start controller "$BIN/controller" run "${ZENOH[@]}" --listen "$EP_C" --start "$SX" "$SY" "$SYAW"
fi
start watcher "$PY" scripts/demo_watch.py --connect "$EP_C" --connect "$EP_P" --map "$MAP" --out "$OUT" \
    --timeout "$TIMEOUT" --ready-file "$OUT/.ready"
WATCHER=${PIDS[-1]}
for _ in $(seq 300); do [ -e "$OUT/.ready" ] && break; sleep 0.1; done
start planner .venv/bin/footfall-planner --map "$MAP" --map-goal --seed "${FOOTFALL_SEED:-1}" --publish-period 0.25 \
    "${ZENOH[@]}" --listen "$EP_P" --connect "$EP_C"

step "Walking to the goal (timeout $TIMEOUT s)"
set +e
wait "$WATCHER"
STATUS=$?
set -e
cat "$OUT/watcher.log"

step "Stopping"
# Planner first (the controller then times out its inputs), the robot, then the controller, then
# the recorder.
order=(planner robot controller bridge)
for name in "${order[@]}"; do
    for i in "${!NAMES[@]}"; do
        [ "${NAMES[$i]}" = "$name" ] || continue
        pid=${PIDS[$i]}
        kill -0 "$pid" 2>/dev/null || continue
        kill -TERM "$pid"
        wait "$pid" && echo "stopped $name" || echo "stopped $name (exit status $?)"
    done
done
PIDS=()

step "Controller summary"
sed -n '/^controller stopped/,$p' "$OUT/controller.log"
if [ "$ROBOT" = 1 ]; then
    step "Robot summary (footfall-sim robot)"
    cat "$OUT/robot.log"
fi
if [ "$RECORD" = 1 ]; then
    step "Recording"
    tail -n 20 "$OUT/bridge.log"
    "$BIN/bridge" info "$OUT/demo.mcap" | head -n 20
fi
step "Result"
ls -l "$OUT"
printf 'demo took %d s (including the build); goal %s\n' "$SECONDS" \
    "$([ $STATUS = 0 ] && echo reached || echo 'NOT reached')"
exit $STATUS
