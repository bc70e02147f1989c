#!/usr/bin/env bash
# The main job: the hardware-free autonomous scan, end to end.
#
#   1. set-up (idempotent) and a build of whatever is missing;
#   2. the demo's virtual patient (subject 17 of the v2 patients: one that no shipped model
#      trained on or was chosen on) into data/demo/phantom_v2_subject17;
#   3. `sononav launch launch_scripts/sim_scan.yaml`: simulated iiwa + probe, us_image,
#      confidence_map, rl_policy, view_recognizer, coordinator, impedance_command and a bag
#      recorder, over loopback DDS; on v2 the coordinator runs the checks after each search
#      and the fine placement (SONONAV_CHECKS, below), each sweep image a robot move;
#   4. `sononav acquire psl psap tsp --start-away 30,30`: the three views in turn through
#      /scan/acquire_view, each from a random start at least 30 mm and 30° from the view (the
#      probe is placed there first), a table (steps, final position / orientation error, SSIM,
#      outcome) and a figure per view;
#   5. stops the graph (SIGINT: the bag is finished) and rebuilds the table from the bag alone.
#
# Output: data/demo/ (results.yaml, psl.png, psap.png, tsp.png, scan.mcap, launch.log).
# Environment: ROS_DOMAIN_ID (default 42), SONONAV_DEMO_OUT, SONONAV_MAX_STEPS (default 120),
# SONONAV_DEMO_SUBJECT (default 17), SONONAV_DEMO_SEED (the starts; default 0),
# SONONAV_DEMO_REPEAT (rounds of the three views; default 1), SONONAV_DEMO_MODEL (the virtual
# patient, v2 or v1; default v2), SONONAV_POLICY (policy stem with {view}), SONONAV_RECOGNIZER
# (recognizer stem) and SONONAV_CHECKS (the coordinator's checks after each search, e.g.
# lc+ml+fp; empty = none). Defaults: the shipped models/rl_policy/v2/{view}_asr, v2_cpu_nomsf
# and lc+ml+fp (the checks' plans are calibrated on v2 patients). No models are shipped for
# v1 any more: SONONAV_DEMO_MODEL=v1 needs SONONAV_POLICY and SONONAV_RECOGNIZER (e.g. the
# retired v1 files from git history, models/rl_policy/README.md) and runs without checks.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
say() { printf '[demo] %s\n' "$*"; }

bash launch_scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOCALHOST_ONLY=1
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export OMP_NUM_THREADS=1
export ROS_DISTRO="${ROS_DISTRO:-jazzy}"
OUT="${SONONAV_DEMO_OUT:-$ROOT/data/demo}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"

say "building the nodes (dev profile, shared with the tests)"
cargo build --workspace --bins --quiet
BIN="$ROOT/target/debug"

SUBJECT="${SONONAV_DEMO_SUBJECT:-17}"
MODEL="${SONONAV_DEMO_MODEL:-v2}"
PH="$OUT/phantom_subject$SUBJECT"
if [ "$MODEL" = v2 ]; then
    V2_POLICY="$ROOT/models/rl_policy/v2/{view}_asr"
    export SONONAV_POLICY="${SONONAV_POLICY-$V2_POLICY}"
    export SONONAV_RECOGNIZER="${SONONAV_RECOGNIZER-$ROOT/models/view_recognizer/v2_cpu_nomsf}"
    export SONONAV_CHECKS="${SONONAV_CHECKS-lc+ml+fp}"
elif [ -z "${SONONAV_POLICY:-}" ] || [ -z "${SONONAV_RECOGNIZER:-}" ]; then
    say "SONONAV_DEMO_MODEL=$MODEL: no models are shipped for it; set SONONAV_POLICY and SONONAV_RECOGNIZER"
    exit 2
fi
[ -z "${SONONAV_CHECKS:-}" ] || say "checks after each search: $SONONAV_CHECKS (each sweep image is a robot move: minutes per view)"
[ "$MODEL" = v1 ] || PH="$OUT/phantom_${MODEL}_subject$SUBJECT"
if [ ! -f "$PH/phantom.mha" ]; then
    say "generating the demo's patient (subject $SUBJECT, $MODEL)"
    "$BIN/sononav" phantom --model "$MODEL" --subject "$SUBJECT" --out "$PH"
fi
export SONONAV_PHANTOM="$PH/phantom.mha"
export SONONAV_VIEWS="$PH/views.yaml"
export SONONAV_BAG="$OUT/scan.mcap"
rm -f "$SONONAV_BAG" "$OUT/results.yaml"

say "launching the graph (log: $OUT/launch.log)"
"$BIN/sononav" launch launch_scripts/sim_scan.yaml > "$OUT/launch.log" 2>&1 < /dev/null &
LAUNCH=$!
say "watch it live: in the Foxglove app, Open connection → ws://127.0.0.1:${SONONAV_FOXGLOVE_PORT:-8765}, then import launch_scripts/foxglove_layout.json"
LAUNCH_RC=0
stop_graph() {
    if kill -0 "$LAUNCH" 2>/dev/null; then
        kill -INT "$LAUNCH" 2>/dev/null || true
    fi
    wait "$LAUNCH" 2>/dev/null || LAUNCH_RC=$?
}
trap stop_graph EXIT

say "acquiring PSL, PSAP and TSP, each from a random start ≥ 30 mm and 30° from it"
status=0
# The sweeps of the checks take minutes per view: a longer limit per view with them.
TIMEOUT=600
[ -z "${SONONAV_CHECKS:-}" ] || TIMEOUT=1800
"$BIN/sononav" acquire psl psap tsp --max-steps "${SONONAV_MAX_STEPS:-120}" --timeout "$TIMEOUT" \
    --start-away 30,30 --seed "${SONONAV_DEMO_SEED:-0}" --repeat "${SONONAV_DEMO_REPEAT:-1}" \
    --phantom "$PH" --out "$OUT" || status=$?

say "stopping the graph"
stop_graph
trap - EXIT
if [ "$LAUNCH_RC" != 0 ]; then
    say "the graph failed (exit $LAUNCH_RC); the end of $OUT/launch.log:"
    tail -n 20 "$OUT/launch.log"
    status=1
fi

say "the same table from the bag alone ($SONONAV_BAG)"
"$BIN/sononav" bag info "$SONONAV_BAG"
if [ -f "$OUT/results.yaml" ]; then
    "$BIN/sononav" acquire --from-bag "$SONONAV_BAG" --phantom "$PH" --expect "$OUT/results.yaml" || status=1
fi
say "every message of the bag decoded by a third-party reader (mcap-ros2-support) with its schema"
"$ROOT/.venv/bin/python" launch_scripts/mcap_decode_all.py "$SONONAV_BAG" \
    --require /tf /tf_static /joint_states /robot_description /viz/markers /us/image /scan/status || status=1
say "figures: $OUT/psl.png $OUT/psap.png $OUT/tsp.png"
exit "$status"
