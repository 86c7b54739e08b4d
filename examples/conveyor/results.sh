#!/usr/bin/env bash
# Reproduce the conveyor paper's experiments (section V) with manip's own commands, and
# write the report `manip analyse` makes of them as docs/results-conveyor.md (figures in
# docs/results-conveyor_files/).
#
#   bash examples/conveyor/results.sh [PICKS] [WORKERS]   # defaults: 100 picks, 1 worker
#
# Four conditions, PICKS picks each, over the whole conveyor object set (the config's
# conveyor.objects: candlestick, tallbottle, shoe, spritzer, smallbasket, bigbasket,
# cycled over the picks), all with the run seed 0, so each planner sees the same objects
# at the same places and yaws (paired comparison):
#   static  (belt stopped)        × OMPL RRTConnect (planning_time 0.2 s, the default)
#   static                        × ARA* (planning_time 0.5 s: its first solution takes
#   dynamic (belt at 0.33 m/s)    × OMPL                            ~100–300 ms here)
#   dynamic                       × ARA*
# `manip analyse` then gives success with its 95% interval per mode × planner, seconds
# per pick, perception and planning timings (tables and histograms), failures by cause,
# localization error by object, the belt speed estimate and the paper's figures beside.
#
# Duration of the full script (400 picks): about 40 minutes on one free core, ~2,300
# CPU-seconds: ~1.5 s per static pick, ~10 s per dynamic pick (640×480 frames rendered at
# 15 Hz over an ~8 s cycle), plus ~2 s per command started; WORKERS=2 on two free cores
# about halves it (2026-12-18, quiet machine: 14.6 minutes; 2026-12-17: 16, static 1.2 min per condition,
# dynamic 6.5 min). Measured from CPU times, the machine being shared: the PICKS=4 smoke
# run (16 picks and the report) used 81 CPU-s, 8 min of wall time at load 12 on 2 cores.
# Time is honest (the belt moves while perception and planning think), so a loaded
# machine lowers dynamic success: keep WORKERS at most the number of free cores.
#
# Runs go to runs/conveyor-results/<condition>/ in the repository (OUT=DIR to change it).
# A condition is rerun from scratch unless RESUME=1 and it finished before (its marker
# .done-<condition> exists), so the report always pools one run per condition.
# REPORT=FILE writes the report elsewhere (e.g. for a short check).
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
picks="${1:-100}"
workers="${2:-1}"
cd "$repo"
# relative to the repository: the report names its runs and command lines by these paths
out="${OUT:-runs/conveyor-results}"
report="${REPORT:-docs/results-conveyor.md}"
mkdir -p "$out"

run() {  # run NAME ARGS...: one condition, skipped if RESUME=1 and its marker exists
  local name="$1"; shift
  if [[ "${RESUME:-0}" == 1 && -f "$out/.done-$name" ]]; then return; fi
  rm -rf "${out:?}/$name" "$out/.done-$name"
  manip simulate-conveyor "$@" --picks "$picks" --workers "$workers" --seed 0 \
    --runs-dir "$out/$name" -q
  touch "$out/.done-$name"
}

arastar=(--planner arastar --set conveyor.planning_time=0.5)
run static-ompl --mode static --planner ompl
run static-arastar --mode static "${arastar[@]}"
run dynamic-ompl --mode dynamic --belt-speed 0.33 --planner ompl
run dynamic-arastar --mode dynamic --belt-speed 0.33 "${arastar[@]}"

manip analyse "$out" --report "$report" -q
# what the tables cannot say: how this setting differs from the paper's (the figures above
# are measured; this part is the same whatever they are)
cat >> "$report" <<'NOTES'

## Where manip's set-up differs from the paper's

- **The robot.** Two Franka Pandas (7-DOF, published velocity, acceleration and jerk
  limits) with parallel-jaw hands instead of the PR2's arms. The paper's 6.7 s per static
  pick was limited by the PR2's arm speed; the Panda moves faster, so the cycle here is
  set by the motions between belt, bin and waiting pose, and by the holds for the fingers
  to close and open.
- **Perception runs on rendered frames** (pybullet's TinyRenderer, 640×480 with a
  Kinect-like depth noise model), on the CPU; the paper's 53 ms per frame used a GPU.
  Rendering is the sensor and is not charged; processing is, and the belt keeps moving
  meanwhile.
- **Time is honest but load-dependent.** The simulation advances by the measured wall
  time of perception and planning, so the same command on a loaded machine misses more
  moving objects. The timing figures above were measured on a 2-core machine shared
  with other jobs: the benchmarks (`python -m benchmarks`) measure the same code alone.
- **Success is stricter**: a pick counts only when the object ends in the bin once the
  arm is back at its waiting pose (the paper counted a completed pick-and-place). Objects
  hooked on the hand and carried out of the bin (a basket's handle, a candlestick's cup)
  count as `dropped`.
- **Objects and grasps** are manip's models of the paper's object set and grasps
  sampled and verified in pybullet (`manip record-grasp`), not the paper's database.
- **Deviations of method** (docs/conveyor.md, "Deviations from the paper"): upright
  constraint as tilt of the vertical (yaw free), ARA* lattice in rotation-vector
  coordinates, lateral velocity ignored in the arrival prediction, re-timing from newer
  tracks during the wait, and motions through the waypoints of hand lines.
NOTES
echo "wrote $report"
