#!/usr/bin/env bash
# Reproduce the tactile paper's simulation experiments (section 5.1, Figures 7, 8 and 9)
# with manip's own commands, and write the report `manip analyse` makes of them as
# docs/results-tactile.md (figures in docs/results-tactile_files/).
#
#   bash examples/tactile/results.sh [TRIALS] [WORKERS]     # defaults: 100 trials, all cores
#
# Figures 7 and 8: every built-in tactile object, open-loop, rrg-goal and rrg-info
# (depth 2, as the paper), at low (1 cm, 1 cm, 3°) and high (5 cm, 5 cm, 30°) uncertainty.
# Figure 9: the drill at high uncertainty, rrg-goal, rrg-info at depths 1, 2, 3 and
# rrg-info-entropy, with the target success varied from 10% to 90%.
# A mesh object: a pentagonal prism written here as an OBJ file (not in the repository),
# modelled with `manip model-object`, its Barrett grasps sampled and verified and its goal
# region measured with `manip record-grasp`, then every strategy at both levels.
# The report's success rates carry 90% Clopper-Pearson intervals (the paper's 90% bounds).
#
# How long (estimate from measured episode times, see "Time" below): about 75 minutes on
# 2 workers of an idle 2-core machine for the default 100 trials, of which about 20 are
# the observation tables (computed once into wrt/, reused by later invocations while
# their inputs do not change); a machine shared with other jobs takes longer.
#
# Subsets (e.g. a smoke run): OBJECTS="box drill" (default: all ten), FIG9=0 skips Figure
# 9's drill conditions (FIG9_TRIALS=N runs them with N trials), MESH=0 the mesh object. Runs go to runs/tactile-results/ in the
# repository (kept between invocations: with RESUME=1 conditions whose run finished are
# skipped).
#
# Time. Episode CPU seconds measured with the free-space skips of manipcli.sim.tactile
# (python -m benchmarks --only tactile_episode: box, rrg-info depth 1, high uncertainty,
# 1.8 s per episode of 8.8 actions, 0.19 s per action; before the skips 5.8 s and
# 0.53 s, on the same loaded machine), and from `results.sh 2` on the box and the drill:
# an open-loop episode about 0.6 s, rrg-goal and rrg-info about 0.2 s per action plus
# rrg-info's selection (depth 2: about 0.1 s per choice; depth 3: up to 1.1 s), and per
# condition about 15 s of process start-up and set-up (reduced observation space) per
# worker. 8,500 episodes of 1 to 11 actions and 95 conditions: about 55 minutes of
# episodes and set-up on 2 workers, plus the tables.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
trials="${1:-100}"
workers="${2:-$(python3 -c 'import os; print(len(os.sched_getaffinity(0)))')}"
out="$repo/runs/tactile-results"
mkdir -p "$out"
cd "$repo"

run() {  # run NAME ARGS...: one condition, skipped if RESUME=1 and its marker exists
  local name="$1"; shift
  if [[ "${RESUME:-0}" == 1 && -f "$out/.done-$name" ]]; then return; fi
  manip simulate-tactile "$@" --trials "${n:-$trials}" --workers "$workers" --runs-dir "$out" -q
  touch "$out/.done-$name"
}

read -r -a objects <<< "${OBJECTS:-box can cup teacup drill pitcher cooler bottle bowl mug}"
for object in "${objects[@]}"; do
  for level in low high; do
    for strategy in open-loop rrg-goal rrg-info; do
      run "$object-$level-$strategy" --object "$object" --strategy "$strategy" --depth 2 \
        --uncertainty "$level"
    done
  done
done

if [[ "${FIG9:-1}" == 1 ]]; then
  n="${FIG9_TRIALS:-$trials}"
  for target in 0.1 0.3 0.5 0.7 0.9; do
    run "drill-goal-$target" --object drill --strategy rrg-goal --uncertainty high \
      --target-success "$target"
    for depth in 1 2 3; do
      run "drill-info$depth-$target" --object drill --strategy rrg-info --depth "$depth" \
        --uncertainty high --target-success "$target"
    done
    run "drill-entropy-$target" --object drill --strategy rrg-info-entropy --depth 1 \
      --uncertainty high --target-success "$target"
  done
  unset n
fi

write_prism_obj() {  # write_prism_obj FILE HEIGHT X1 Y1 X2 Y2 ...: a prism over a CCW polygon (m)
  local file="$1" h="$2"; shift 2
  awk -v h="$h" -v pts="$*" 'BEGIN {
    n = split(pts, c, " ") / 2
    for (i = 1; i <= n; i++) printf "v %s %s 0\n", c[2 * i - 1], c[2 * i]
    for (i = 1; i <= n; i++) printf "v %s %s %s\n", c[2 * i - 1], c[2 * i], h
    for (i = 2; i < n; i++) printf "f 1 %d %d\n", i + 1, i                  # base, facing down
    for (i = 2; i < n; i++) printf "f %d %d %d\n", n + 1, n + i, n + i + 1  # top, facing up
    for (i = 1; i <= n; i++) {                                             # sides, outwards
      j = i % n + 1
      printf "f %d %d %d\nf %d %d %d\n", i, j, n + j, i, n + j, n + i
    }
  }' > "$file"
}

if [[ "${MESH:-1}" == 1 ]]; then
  # The mesh object lives in its own folder (its objects/, grasps/ and wrt/ there, none in
  # the repository); its runs go to $out with the others. An irregular pentagon, 11 × 7 cm,
  # 11 cm tall: no rotational symmetry, no face pair as simple as the box's.
  mesh="$out/wedge"
  mkdir -p "$mesh"
  (
    cd "$mesh"
    if [[ ! -f objects/wedge/model.toml || "${RESUME:-0}" != 1 ]]; then
      write_prism_obj wedge.obj 0.11  0 0  0.09 0  0.10 0.04  0.05 0.07  -0.01 0.05
      manip model-object wedge --mesh wedge.obj --runs-dir "$out" -q
      manip record-grasp wedge --hand barrett --sample 12 --verify --workers "$workers" \
        --runs-dir "$out" -q
      manip record-grasp wedge --hand barrett --goal-region auto --workers "$workers" \
        --runs-dir "$out" -q
    fi
    for level in low high; do
      for strategy in open-loop rrg-goal rrg-info rrg-info-entropy; do
        run "wedge-$level-$strategy" --object wedge --strategy "$strategy" --depth 2 \
          --uncertainty "$level"
      done
    done
  )
fi

manip analyse "$out" --confidence 0.9 --interval clopper-pearson \
  --report "$repo/docs/results-tactile.md" -q
echo "wrote $repo/docs/results-tactile.md"
