#!/usr/bin/env bash
# Reproduce the post-grasp paper's experiments (section 4, Figures 4 and 6) with manip's own
# commands, and write the report `manip analyse` makes of them as docs/results-post-grasp.md
# (figures in docs/results-post-grasp_files/).
#
#   bash examples/postgrasp/results.sh [GRASPS] [TRIALS] [VALIDATION] [WORKERS]
#        # defaults: 2000 grasps, 1000 perturbed trials and 500 validation trials per task,
#        # all cores
#
# 1. `collect grasps`: GRASPS blind grasps of markers from the bin;
# 2. `fit-sensing` on them alone (models/sensing-grasps): prior, GP likelihood, posterior
#    grid; held-out log-likelihood and coverage of the 50% / 90% posterior regions (the
#    figures of a dedicated grasp set, for comparison with step 5's);
# 3. `collect task --policy perturb` for place, drop and insert: TRIALS trials each, the
#    action parameter p = x + ε with ε uniform in the task's own ±Δr × ±Δθ box
#    (plugins.tasks.<task>.perturb; override with PERTURB_PLACE=0.015,0.35 etc.);
# 4. `fit-task` per task: φ(ε; z) (φ conditioned on the readings, kept if it predicts the
#    held-out outcomes better than the paper's φ(ε); docs/post-grasp.md, *Calibration*) and
#    the mean predictive std against trials (Fig. 4 bottom);
# 4b. `fit-sensing` on the grasps of steps 1 and 3 together (models/sensing, the model the
#    predictions use): every attempt of a task trial is a blind grasp from a fresh bin, so
#    its held grasp is a sensing pair like those of `collect grasps` (docs/post-grasp.md,
#    *One data set*); 3 x 1,000 task trials hold ~2,760 of them;
# 5. recalibration per task (a deviation from the paper, docs/post-grasp.md,
#    *Calibration*): `collect task --policy predicted` with the fitted models, CALIBRATION
#    trials (default VALIDATION), then `fit-task --calibrate`: the increasing map of their
#    raw predictions onto their outcomes (beta calibration), saved as models/task-T-calibrated;
# 6. `collect task --policy predicted` per task with the recalibrated model: VALIDATION
#    trials each on grasps of their own, the best action from the finger encoders alone
#    (the same action the raw model chooses), with its predicted probability (calibrated)
#    and the raw one (the validation);
# 7. `manip analyse` of all of it but the calibration trials: calibration (reliability
#    diagram, ECE, and the raw predictions' ECE) and success rate against the fraction of
#    grasps kept as the abort threshold rises (Fig. 6), the sensing and task models'
#    figures, into REPORT (default docs/results-post-grasp.md), followed by the paper's
#    figures beside manip's and the recalibration maps (examples/postgrasp/compare_paper.py).
#
# Runs go to runs/postgrasp-results/ in the repository (OUT=... to change it), one folder
# per step, models to its models/ folder. The folders are kept between invocations: with
# RESUME=1 a step whose run already finished is skipped (a step cut short is redone from
# scratch). Every step has its own seed, SEED·100 + its number in the order below (SEED
# default 1): the trials of a step draw their bins and grasps from the seed and the trial's
# index, so steps sharing a seed would grasp the same markers the same way, and the
# validation would re-run grasps the models were fitted on.
#
# Duration. The full size (2,000 grasps, 3 x 1,000 perturbed and 3 x 500 predicted
# trials), 2026-12-18 at 433d8b8 on the quiet 2-core machine with WORKERS=2, took 34
# minutes end to end: collect grasps 3 min (11 grasps/s, 23 % singulate one marker:
# 466 held), each 1,000 perturbed task trials 6-6.5 min (a trial grasps from refilled bins
# until one marker is held), each 500 predicted trials 3 min, the fits 4-10 s each,
# analyse under a minute. On a machine shared with other jobs it takes several times
# longer (the 2026-12-17 smoke runs, 400 80 40 2, took 33-35 minutes). TRIALS and
# VALIDATION count task trials: the judged ones (a marker held) are ~92 % of them. GRASPS
# counts blind grasps: 2,000 give ~470 held (x, z) pairs; with the perturbed trials' held
# grasps (~2,760 of their ~12,300 blind grasps) the sensing model has ~3,230, where the
# paper's Fig. 3 has 2,000 pairs. The recalibration step
# adds 3 x CALIBRATION predicted trials (3 min each 500 quiet) and three fits of a second
# each: about 44 minutes quiet in all (2026-12-18 it took 80 minutes beside another job).
# The 3 x 1,000 perturbed trials (the paper's data set: docs/post-grasp.md, "One data
# set") took 26.5 minutes quiet at d32cd1c (place 546 s, drop 510 s, insert 536 s).
# The committed report: `RESUME=1 CALIBRATION=1000 bash examples/postgrasp/results.sh 2000
# 1000 1000 2` (1,000 calibration and 1,000 validation trials per task; 1,000 predicted
# trials take 6-7 minutes quiet), docs/post-grasp.md "The report of 2026-12-18 12:39".
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
grasps="${1:-2000}"
trials="${2:-1000}"
validation="${3:-500}"
calibration="${CALIBRATION:-$validation}"
workers="${4:-$(python3 -c 'import os; print(os.cpu_count())')}"
cd "$repo"
# relative to the repository: the report names its runs and command lines by these paths
out="${OUT:-runs/postgrasp-results}"
report="${REPORT:-docs/results-post-grasp.md}"
seed="${SEED:-1}"
models="$out/models"
tasks=(place drop insert)
mkdir -p "$out" "$models"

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
step fit-sensing-grasps fit-sensing "$out"/grasps/*.mcap --out "$models/sensing-grasps"

for task in "${tasks[@]}"; do
  var="PERTURB_${task^^}"
  perturb=()
  if [[ -n "${!var:-}" ]]; then perturb=(--perturb "${!var}"); fi
  step "perturb-$task" collect task --task "$task" --trials "$trials" "${perturb[@]}" \
    --workers "$workers"
  step "fit-task-$task" fit-task "$out/perturb-$task"/*.mcap --task "$task" \
    --out "$models/task-$task"
done

# the sensing model of the predictions: the held grasps of the blind grasps and of the
# perturbed task trials (validation and calibration grasps stay out of it)
sensing_runs=("$out"/grasps/*.mcap)
for task in "${tasks[@]}"; do sensing_runs+=("$out/perturb-$task"/*.mcap); done
step fit-sensing fit-sensing "${sensing_runs[@]}" --out "$models/sensing"

# recalibration: predicted trials of the fitted models (their own grasps, not the
# validation's: each step has its own seed), and the map of their predictions onto their
# outcomes, saved with a copy of the model (the same actions, calibrated probabilities)
for task in "${tasks[@]}"; do
  step "calibrate-$task" collect task --task "$task" --policy predicted \
    --sensing-model "$models/sensing" --task-model "$models/task-$task" \
    --trials "$calibration" --workers "$workers"
  step "recalibrate-$task" fit-task "$out/calibrate-$task"/*.mcap --task "$task" \
    --calibrate "$models/task-$task" --out "$models/task-$task-calibrated"
done

for task in "${tasks[@]}"; do
  step "predicted-$task" collect task --task "$task" --policy predicted \
    --sensing-model "$models/sensing" --task-model "$models/task-$task-calibrated" \
    --trials "$validation" --workers "$workers"
done

analysed=("$out/grasps" "$out/fit-sensing-grasps" "$out/fit-sensing")
for task in "${tasks[@]}"; do
  analysed+=("$out/perturb-$task" "$out/fit-task-$task" "$out/predicted-$task")
done
rm -rf "$out/analyse"
manip analyse "${analysed[@]}" --report "$report" --runs-dir "$out/analyse" --json -q \
  > "$out/analyse.json"
python3 "$repo/examples/postgrasp/compare_paper.py" "$out/analyse.json" "$report" "$models"
echo "wrote $report"
