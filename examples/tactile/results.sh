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
#
# Runs go to runs/tactile-results/ in the repository (kept between invocations: a second
# invocation with RESUME=1 skips conditions whose run already finished).
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
trials="${1:-100}"
workers="${2:-$(python3 -c 'import os; print(os.cpu_count())')}"
out="$repo/runs/tactile-results"
mkdir -p "$out"
cd "$repo"

run() {  # run NAME ARGS...: one condition, skipped if RESUME=1 and its marker exists
  local name="$1"; shift
  if [[ "${RESUME:-0}" == 1 && -f "$out/.done-$name" ]]; then return; fi
  manip simulate-tactile "$@" --trials "$trials" --workers "$workers" --runs-dir "$out" -q
  touch "$out/.done-$name"
}

objects=(box can cup teacup drill pitcher cooler bottle bowl mug)
for object in "${objects[@]}"; do
  for level in low high; do
    for strategy in open-loop rrg-goal rrg-info; do
      run "$object-$level-$strategy" --object "$object" --strategy "$strategy" --depth 2 \
        --uncertainty "$level"
    done
  done
done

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

manip analyse "$out" --report "$repo/docs/results-tactile.md" -q
echo "wrote $repo/docs/results-tactile.md"
