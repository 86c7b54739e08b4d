#!/usr/bin/env bash
# Reproduce the post-grasp paper's experiments (section 4, Figures 4 and 6) with manip's own
# commands, and write the report `manip analyse` makes of them as docs/results-post-grasp.md
# (figures in docs/results-post-grasp_files/).
#
#   bash examples/postgrasp/results.sh [GRASPS] [TRIALS] [VALIDATION] [WORKERS]
#        # defaults: 2000 grasps, 1000 perturbed trials and 500 validation trials per task,
#        # all cores
#
# 1. `collect grasps`: GRASPS blind grasps of markers from the bin (the sensing data set);
# 2. `fit-sensing` on them: prior, GP likelihood, posterior grid; held-out log-likelihood
#    and coverage of the 50% / 90% posterior regions;
# 3. `collect task --policy perturb` for place, drop and insert: TRIALS trials each, the
#    action parameter p = x + ε with ε uniform in the task's own ±Δr × ±Δθ box
#    (plugins.tasks.<task>.perturb; override with PERTURB_PLACE=0.015,0.35 etc.);
# 4. `fit-task` per task: φ(ε) and its mean predictive std against trials (Fig. 4 bottom);
# 5. `collect task --policy predicted` per task: VALIDATION trials each, the best action
#    from the finger encoders alone, with its predicted probability (the validation);
# 6. `manip analyse` of all of it: calibration (reliability diagram, ECE) and success rate
#    against the fraction of grasps kept as the abort threshold rises (Fig. 6), the
#    sensing and task models' figures, into REPORT (default docs/results-post-grasp.md),
#    followed by the paper's figures beside manip's (examples/postgrasp/compare_paper.py).
#
# Runs go to runs/postgrasp-results/ in the repository (OUT=... to change it), one folder
# per step, models to its models/ folder. The folders are kept between invocations: with
# RESUME=1 a step whose run already finished is skipped (a step cut short is redone from
# scratch). Every step has its own seed, SEED·100 + its number in the order below (SEED
# default 1): the trials of a step draw their bins and grasps from the seed and the trial's
# index, so steps sharing a seed would grasp the same markers the same way, and the
# validation would re-run grasps the models were fitted on.
#
# Duration. Two smoke runs (`bash examples/postgrasp/results.sh 400 80 40 2`, 2026-12-17,
# 2 workers on the shared 2-core machine while other engineers' jobs and test suites ran)
# took 35 and 33 minutes end to end and measured:
#   collect grasps       1.0-1.3 grasps/s (10-12.5 % singulate one marker)
#   collect task         0.16-0.30 trials/s (perturb), ~0.26 trials/s (predicted); a trial
#                        takes ~6 grasps from a refilled bin, 70-75 % hold a marker within
#                        the 10 allowed (postgrasp.collect.grasp.max_attempts) and are judged
#   fit-sensing, fit-task  10 s each on these sizes; analyse ~20 s
# At those rates the full size (2,000 grasps, 3 x 1,000 perturbed and 3 x 500 predicted
# trials) takes about 0.5 h + 3.8 h + 1.6 h = 6 hours with 2 workers on that loaded
# machine, about 2-3 hours on a quiet one, twice that with 1 worker. TRIALS and VALIDATION
# count task trials: the judged ones (a marker held) are the 70-75 % above. GRASPS counts
# blind grasps: at this hand's singulation 2,000 give ~230 held (x, z) pairs, where the
# paper's Fig. 3 has 2,000 pairs; GRASPS=18000 matches that (about 4 more hours).
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
grasps="${1:-2000}"
trials="${2:-1000}"
validation="${3:-500}"
workers="${4:-$(python3 -c 'import os; print(os.cpu_count())')}"
out="${OUT:-$repo/runs/postgrasp-results}"
report="${REPORT:-$repo/docs/results-post-grasp.md}"
seed="${SEED:-1}"
models="$out/models"
tasks=(place drop insert)
mkdir -p "$out" "$models"
cd "$repo"

n_step=0
step() {  # step NAME ARGS...: one manip command whose run goes to $out/NAME, skipped if
          # RESUME=1 and it finished before; otherwise its folder is emptied first
  local name="$1"; shift
  n_step=$((n_step + 1))
  if [[ "${RESUME:-0}" == 1 && -f "$out/.done-$name" ]]; then
    echo "skip $name (done)"; return
  fi
  rm -rf "${out:?}/$name" "$out/.done-$name"
  echo "== $name: manip $* --seed $((seed * 100 + n_step))"
  manip "$@" --seed "$((seed * 100 + n_step))" --runs-dir "$out/$name" -q
  touch "$out/.done-$name"
}

step grasps collect grasps --trials "$grasps" --workers "$workers"
step fit-sensing fit-sensing "$out"/grasps/*.mcap --out "$models/sensing"

for task in "${tasks[@]}"; do
  var="PERTURB_${task^^}"
  perturb=()
  if [[ -n "${!var:-}" ]]; then perturb=(--perturb "${!var}"); fi
  step "perturb-$task" collect task --task "$task" --trials "$trials" "${perturb[@]}" \
    --workers "$workers"
  step "fit-task-$task" fit-task "$out/perturb-$task"/*.mcap --task "$task" \
    --out "$models/task-$task"
done

for task in "${tasks[@]}"; do
  step "predicted-$task" collect task --task "$task" --policy predicted \
    --sensing-model "$models/sensing" --task-model "$models/task-$task" \
    --trials "$validation" --workers "$workers"
done

analysed=("$out/grasps" "$out/fit-sensing")
for task in "${tasks[@]}"; do
  analysed+=("$out/perturb-$task" "$out/fit-task-$task" "$out/predicted-$task")
done
rm -rf "$out/analyse"
manip analyse "${analysed[@]}" --report "$report" --runs-dir "$out/analyse" --json -q \
  > "$out/analyse.json"
python3 "$repo/examples/postgrasp/compare_paper.py" "$out/analyse.json" "$report"
echo "wrote $report"
