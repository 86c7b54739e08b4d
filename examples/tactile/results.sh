#!/usr/bin/env bash
# Reproduce the tactile paper's simulation experiments (section 5.1, Figures 7, 8 and 9)
# with manip's own commands, and write the report `manip analyse` makes of them as
# docs/results-tactile.md (figures in docs/results-tactile_files/).
#
#   bash examples/tactile/results.sh [TRIALS] [WORKERS]     # defaults: 100 trials, all cores
#
# Figures 7 and 8: every built-in tactile object, open-loop, rrg-goal and rrg-info
# (depth 2, as the paper), at low (1 cm, 1 cm, 3°) and high (5 cm, 5 cm, 30°) uncertainty,
# at the paper's target success of 0.9; and rrg-info again at 0.99 (docs/tactile.md, "The
# target success and the success targets": 2,000 more episodes, about 3,000 s of CPU).
# Figure 9: the drill at high uncertainty, rrg-goal, rrg-info at depths 1, 2, 3 and
# rrg-info-entropy, with the target success varied from 10% to 90%, and at 99%.
# A mesh object: a pentagonal prism written here as an OBJ file (not in the repository),
# modelled with `manip model-object`, its Barrett grasps sampled and verified and its goal
# region measured as a set of errors with `manip record-grasp --goal-region map`, then
# every strategy at both levels.
# The report's success rates carry 90% Clopper-Pearson intervals (the paper's 90% bounds).
#
# How long: about 2 h 15 min on 2 workers of an idle 2-core machine for the default 100
# trials (Figure 9 at 300), estimated below from measured per-trial times; a machine shared with
# other jobs takes longer. The observation tables are computed once into wrt/ and reused by
# later invocations while their inputs do not change.
#
# Subsets (e.g. a smoke run): OBJECTS="box drill" (default: all ten; "" none), FIG9=0 skips
# Figure 9 (FIG9_TRIALS=N runs it with N trials; default three times TRIALS), MESH=0 the
# mesh object.
# Runs go to runs/tactile-results/<condition>/ in the repository (kept between invocations:
# with RESUME=1 conditions whose run finished are skipped, one cut short is redone). Do not
# edit this file while it runs (bash reads it as it goes).
#
# Time (CPU seconds of one process per trial, set-up excluded, measured 2026-12-17 on the
# shared machine with timers wrapped around the phases of manipcli.sim.tactile, the
# final lift and the episode loop, 3-4 trials per case, seed 7):
#   per trial (high uncertainty, 11 WRTs: most episodes run to --max-actions, see
#   docs/tactile.md "Where the trials fail"): open-loop 0.16-0.24 s; rrg-goal 1.4-1.7 s;
#   rrg-info depth 1 and rrg-info-entropy 1.6-1.9 s; depth 2 1.6-2.1 s; depth 3 2.9-3.5 s
#   (its selection 1.6 s of it). Episodes that stop early cost less: the can's rrg-info at
#   low uncertainty (3 WRTs) 0.46 s.
#   Where a WRT's time goes (box rrg-info depth 2; drill rrg-goal): closing the fingers one
#   by one 28-32 % (a finger that closes fully without touching costs 70-250 simulated
#   steps of its 986 set-points: it accelerates, passes near the object it missed, or waits
#   for a bumped object to come to rest, where nothing may be skipped), guarded moves
#   23-35 % (the approach within 5 mm of the object is stepped), waits 8-12 %, the final
#   squeeze, lift and hold 6-13 % (the 15 cm lift at 0.1 m/s: 360 steps), action selection
#   15 % at depth 2 (0.1 % for rrg-goal), belief updates 7-12 %, world, object and hand
#   set-up 2 %, belief snapshots for the run file 1 %. pybullet's stepSimulation is ~60 % of
#   the physics phases. Tried and not kept (no measurable gain, same outcomes on the same
#   seeds): ending the squeeze and hold once everything is still (a free finger is still
#   closing; 27 of 192 steps saved), caching pybullet_utils' bound functions.
#   Per condition: process start 0.6 s, tables checked 0.1 s, each worker's set-up 0.5 s
#   (3.3 s when it first builds the reduced observation space, kept on disk after).
#   Table sets (7 WRTs): 15-25 s for C-inf objects and at low uncertainty, 60-140 s for the
#   others at high.
# Figures 7/8: 2,000 open-loop episodes 400 s, 2,000 rrg-goal ~2,800 s, 2,000 rrg-info
# ~3,400 s; Figure 9 at 300 trials: 9,000 episodes, 1.5-6 min per condition on 2 workers
# (its target-0.9 rrg-goal and rrg-info depth 2, and depth 2 at 0.99, are also the
# Figures 7/8 drill cells at high uncertainty, not run twice); the mesh object 800 episodes
# ~1,100 s; 110 conditions ~350 s; 22 table sets ~1,300 s (Figure 9 at 100 trials: about
# 95 min on 2 workers, measured 2026-12-24; 65 min with every table already in wrt/).
# Lifting from the goal WRT (the default) saves about one action in the episodes that end
# under δ.
# The lever is the number of WRTs per episode: with goal regions the belief can resolve
# (the risk falling below δ after about 4 actions at high uncertainty, as in the paper) the
# rrg episodes would cost a third of this.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
trials="${1:-100}"
workers="${2:-$(python3 -c 'import os; print(len(os.sched_getaffinity(0)))')}"
cd "$repo"
# relative to the repository (the report names its runs by these paths); the mesh object's
# commands run in a folder of their own and use the absolute one
out="runs/tactile-results"
abs_out="$repo/$out"
mkdir -p "$out"

run() {  # run NAME ARGS...: one condition into $out/NAME, skipped if RESUME=1 and its
         # marker exists; otherwise its folder is emptied first (a condition cut short is
         # redone from scratch, never pooled with its own partial run)
  local name="$1"; shift
  if [[ "${RESUME:-0}" == 1 && -f "$abs_out/.done-$name" ]]; then return; fi
  rm -rf "${abs_out:?}/$name" "$abs_out/.done-$name"
  manip simulate-tactile "$@" --trials "${n:-$trials}" --workers "$workers" \
    --runs-dir "$abs_out/$name" -q
  touch "$abs_out/.done-$name"
}

read -r -a objects <<< "${OBJECTS-box can cup teacup drill pitcher cooler bottle bowl mug}"
fig9="${FIG9:-1}"
# the drill at high uncertainty with rrg-goal and rrg-info depth 2 at 0.9, and rrg-info
# depth 2 at 0.99, belong to Figures 7/8 and to Figure 9: each is run once, as Figure 9's
# when it runs (with its trials), else as Figures 7/8's. Run twice on the same seed the
# second run would only repeat the first's trials (the same true poses, counted once by
# `manip analyse`), at the cost of the time.
shared() { [[ "$fig9" == 1 && "$1" == drill && "$2" == high ]]; }
for object in "${objects[@]}"; do
  for level in low high; do
    for strategy in open-loop rrg-goal rrg-info; do
      [[ "$strategy" != open-loop ]] && shared "$object" "$level" && continue
      run "$object-$level-$strategy" --object "$object" --strategy "$strategy" --depth 2 \
        --uncertainty "$level"
    done
    # manip's risk is calibrated (success ≈ 1 − ρ at the end), so the paper's 0.9 target
    # succeeds about 90 %; the issue's 97 % / 95 % targets are measured at 0.99 (at 0.97
    # a calibrated risk succeeds 97 % on average, below it half the time)
    shared "$object" "$level" && continue
    run "$object-$level-rrg-info-0.99" --object "$object" --strategy rrg-info --depth 2 \
      --uncertainty "$level" --target-success 0.99
  done
done

if [[ "$fig9" == 1 ]]; then
  # three times the trials (300 by default): at 100 the drill's depth 2 and depth 1 cross
  # 90 % within a few trials of each other, and which passes first is the seed's choice
  # (docs/tactile.md, "Figure 9 at 300 trials"). 0.99 is beyond the paper's targets: a
  # calibrated risk at 0.9 succeeds about 90 %, so without it "actions to pass 90 %" is
  # read off each curve's last point, where a seed decides it
  n="${FIG9_TRIALS:-$((3 * trials))}"
  for target in 0.1 0.3 0.5 0.7 0.9 0.99; do
    run "drill-goal-$target" --object drill --strategy rrg-goal --depth 2 --uncertainty high \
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
  mesh="$abs_out/wedge"
  mkdir -p "$mesh"
  (
    cd "$mesh"
    if [[ ! -f objects/wedge/model.toml || "${RESUME:-0}" != 1 ]]; then
      write_prism_obj wedge.obj 0.11  0 0  0.09 0  0.10 0.04  0.05 0.07  -0.01 0.05
      manip model-object wedge --mesh wedge.obj --runs-dir "$abs_out/wedge-model" -q
      manip record-grasp wedge --hand barrett --sample 12 --verify --workers "$workers" \
        --runs-dir "$abs_out/wedge-model" -q
      # the most tolerant grasp becomes the goal; then the set of errors it holds at (as
      # the built-in objects have): its best box is narrower than a grid cell, which the
      # belief cannot resolve (docs/tactile.md)
      manip record-grasp wedge --hand barrett --goal-region auto --workers "$workers" \
        --runs-dir "$abs_out/wedge-model" -q
      manip record-grasp wedge --hand barrett --goal-region map --workers "$workers" \
        --runs-dir "$abs_out/wedge-model" -q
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
  --report docs/results-tactile.md -q
echo "wrote docs/results-tactile.md"
