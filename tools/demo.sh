#!/usr/bin/env bash
# make demo: one closed-loop BARN trial of the ROS stack in the package's simulator, faster than real time.
#
# barn_sim.launch on a generated world (no BARN folder needed): barn_sim + global planner (A*) + lics_node +
# the safety nodelet + barn_trial. Uses the shipped model models/lics.pt when it exists, otherwise the FSMT
# expert (and says so). Prints the BARN result line ("world_idx success collided timeout time nav_metric") and
# writes the trajectory PNG and out.txt under build/demo/.
set -eo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WS="${LICS_WS:-$ROOT/build/ws}"
OUT="$ROOT/build/demo"
SEED="${DEMO_SEED:-3}"
RTF="${DEMO_RTF:-3.0}"
MAX_V="${DEMO_MAX_V:-1.4}"
MODEL="$ROOT/models/lics.pt"

if [ ! -f "$WS/devel/setup.bash" ]; then
  echo "demo: $WS/devel/setup.bash not found: run 'make setup' first" >&2
  exit 1
fi
PORT="$(python3 -c 'import socket; s = socket.socket(); s.bind(("localhost", 0)); print(s.getsockname()[1])')"
export ROS_HOSTNAME=localhost ROS_MASTER_URI="http://localhost:$PORT"
export ROS_HOME="${ROS_HOME:-$ROOT/build/ros_home}"
# shellcheck disable=SC1091
source "$WS/devel/setup.bash"
set -u

if [ -f "$MODEL" ]; then
  POLICY=lics
  echo "=== demo: LiCS policy with the shipped model $MODEL"
else
  POLICY=fsmt
  echo "======================================================================================"
  echo "=== demo: $MODEL does not exist: driving with the FSMT EXPERT, NOT the learned model ==="
  echo "======================================================================================"
fi
echo "=== demo: generated world (seed $SEED), max speed $MAX_V m/s, ${RTF}x real time, A* global planner, safety on"

mkdir -p "$OUT"
rm -f "$OUT/out.txt" "$OUT/trial.png"
start=$(date +%s)
set +e
timeout 110 roslaunch -p "$PORT" "$ROOT/launch/barn_sim.launch" \
  seed:="$SEED" world_idx:="$SEED" policy:="$POLICY" model:="$MODEL" max_v:="$MAX_V" \
  real_time_factor:="$RTF" planner:=astar use_safety:=true out:="$OUT/out.txt" png:="$OUT/trial.png" \
  > "$OUT/roslaunch.log" 2>&1
rc=$?
set -e
end=$(date +%s)
if [ ! -s "$OUT/out.txt" ]; then
  echo "demo: no result line (roslaunch exit $rc); the last lines of $OUT/roslaunch.log:" >&2
  tail -25 "$OUT/roslaunch.log" >&2
  exit 1
fi
grep -E "FATAL|collision at" "$OUT/roslaunch.log" || true
echo "=== demo: BARN result (world_idx success collided timeout time nav_metric):"
tail -1 "$OUT/out.txt"
echo "=== demo: trajectory $OUT/trial.png, log $OUT/roslaunch.log ($((end - start)) s wall)"
