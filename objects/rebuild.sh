#!/usr/bin/env bash
# Rebuild the built-in object library and its parallel-jaw grasps with manip's own
# commands, from each objects/<name>/source.toml. Run from the repository root:
#   bash objects/rebuild.sh            # every object
#   bash objects/rebuild.sh drill can  # some
# Models are written in place (objects/<name>/, source.toml is kept); grasps are
# sampled and verified in pybullet into grasps/<name>.toml (seeded: reproducible): for
# the parallel-jaw hand, and for the tactile paper's objects also the Barrett hand.
set -euo pipefail
cd "$(dirname "$0")/.."
TACTILE="box can cup teacup drill pitcher cooler bottle bowl mug"
names=("$@")
if [ ${#names[@]} -eq 0 ]; then
  for spec in objects/*/source.toml; do names+=("$(basename "$(dirname "$spec")")"); done
fi
runs=$(mktemp -d)
for name in "${names[@]}"; do
  manip model-object "$name" --composite "objects/$name/source.toml" --out objects --runs-dir "$runs" -q
  rm -f "grasps/$name.toml"
  manip record-grasp "$name" --hand parallel-jaw --sample 24 --verify --seed 1 --runs-dir "$runs" -q
  # parallel-jaw grasps chosen by hand where the sampled ones leave a gap on the belt
  # (docs/conveyor.md): the big basket by its handle (an unblocked grasp at every yaw);
  # the spritzer from above closing 30° off its head's axis (every sampled grasp closes
  # along that axis or reaches in from the side: lying across the belt, no grasp was
  # left that neither chases the object nor puts a finger in its path)
  case "$name" in
    bigbasket) manip record-grasp bigbasket --hand parallel-jaw \
         --grasp "0 0 0.305 3.14159 0 0" --grasp "0 0 0.305 3.14159 0 3.14159" \
         --grasp "-0.03 0 0.303 3.14159 0 0" --verify --runs-dir "$runs" -q ;;
    spritzer) manip record-grasp spritzer --hand parallel-jaw \
         --grasp "-0.0024 0.0003 0.2832 3.1416 0.0 -2.5999" \
         --grasp "0.0 0.0 0.284 3.1416 0.0 2.6180" --verify --seed 5 --runs-dir "$runs" -q ;;
  esac
  # the tactile paper's objects also get Barrett hand grasps: their goal grasps; the
  # conveyor's objects too (the tactile system accepts every object with one)
  case " $TACTILE " in
    *" $name "*)
      case "$name" in
        can|bottle|drill|cooler) ;;  # goal grasps chosen by hand, below
        *) manip record-grasp "$name" --hand barrett --sample 16 --verify --seed 1 \
             --runs-dir "$runs" -q ;;
      esac ;;
    marker) ;;  # no sampled Barrett grasp holds it lying flat: one chosen by search, below
    *)
      manip record-grasp "$name" --hand barrett --sample 20 --verify --runs-dir "$runs" -q ;;
  esac
  # goal grasps chosen by hand (the paper's were demonstrated): where sampling finds no
  # Barrett grasp, and enveloping grasps that tolerate more pose error than sampled pinches
  # (docs/tactile.md, "Goal regions"); side grasps start 17 cm back so that the open
  # fingers (12.5 cm) clear the object as the hand comes down to the pregrasp
  case "$name" in
    # the can from above, spread 60°: the three fingers stand around it, so it tolerates
    # about 1.4 cm in every direction (a side grasp: 0.7 cm across its fingers); the can
    # sits 6 mm towards F1/F2, whose inner faces are farther from the palm centre
    can) manip record-grasp can --hand barrett --grasp "0 -0.0061 0.126 3.14159 0 3.14159" \
           --preshape "spread=1.0472" --verify --runs-dir "$runs" -q ;;
    # the bottle the same way, the palm 6 mm above its cap (at 2 mm, 0.227, the palm met the
    # cap when the estimate is on the table and the closing fingers rocked the bottle by
    # 0.03 rad, so F1's reading was gone when the sensors were read), the fingers around its body
    bottle) manip record-grasp bottle --hand barrett --grasp "0 -0.0061 0.232 3.14159 0 3.14159" \
           --preshape "spread=1.0472" --verify --runs-dir "$runs" -q ;;
    drill) manip record-grasp drill --hand barrett --grasp "0.02 0 0.235 3.14159 0 0" \
           --pregrasp-offset 0.15 --verify --runs-dir "$runs" -q ;;
    # the mug and the cup pinched on their wall from above, opposite the mug's handle
    # (F3 in the middle of the opening, F1/F2 outside; the mug's fingers pre-flexed 0.05
    # rad, which centres the errors it holds): about 1.5 cm of error either way, and
    # the mug at any yaw error (the map below); the body grasps around the 8.2 cm mug
    # (0.1 cm of clearance) and the cup's sampled pinch tolerated 0.05-0.4 cm
    mug) manip record-grasp mug --hand barrett --grasp "0 0 0.14 3.14159 0 0" \
           --grasp "0 0 0.16 3.14159 0 1.5708" --verify --runs-dir "$runs" -q
       manip record-grasp mug --hand barrett --grasp "-0.05 0 0.15 3.14159 0 -1.5708" \
           --preshape "f1_prox=0.05,f1_dist=0.0167,f2_prox=0.05,f2_dist=0.0167,f3_prox=0.05,f3_dist=0.0167" \
           --verify --runs-dir "$runs" -q ;;
    cup) manip record-grasp cup --hand barrett --grasp "-0.0465 0 0.15 3.14159 0 -1.5708" \
           --verify --runs-dir "$runs" -q ;;
    # the tea cup's sampled wall pinch (sampled-14 with --seed 1), tilted 13.6° along the
    # wall's taper, come down to straight from above: along its own approach the inner
    # fingers slide down beside the wall and meet the rim when the cup is a few mm off
    # (docs/tactile.md); the goal regions below make it the goal grasp
    teacup) manip record-grasp teacup --hand barrett \
           --grasp "-0.05102 -0.05394 0.13667 2.90435 0 2.40528" --pregrasp-from above \
           --verify --runs-dir "$runs" -q ;;
    cooler) manip record-grasp cooler --hand barrett --grasp "0 0.02 0.29 1.5708 0 0" \
           --pregrasp-offset 0.25 --verify --runs-dir "$runs" -q ;;
    # the pitcher pinched on its side wall from above (F3 inside, F1/F2 outside), fingers
    # pre-flexed 0.1 rad: reachable (its handle from behind needs x = -0.3, outside the
    # workspace), and the 7 mm wall leaves the fingers 3.8 cm either side
    pitcher) manip record-grasp pitcher --hand barrett --grasp "0.02 0.0565 0.276 3.14159 0 3.14159" \
           --preshape "f1_prox=0.1,f1_dist=0.0333,f2_prox=0.1,f2_dist=0.0333,f3_prox=0.1,f3_dist=0.0333" \
           --verify --runs-dir "$runs" -q ;;
    # objects/README.md: chaotic (holds at 17 of 25 poses within ±4 mm), so its region is set
    # from the single-axis trials of --goal-region auto, which finds no symmetric box
    marker) manip record-grasp marker --hand barrett \
           --grasp "0.0120 -0.0040 0.1266 3.1416 0.0000 0.0000" --pregrasp-offset 0.05 \
           --preshape "spread=1.5708,f1_prox=0.09,f1_dist=0.03,f2_prox=0.09,f2_dist=0.03,f3_prox=0.064,f3_dist=0.0213" \
           --verify --runs-dir "$runs" -q
       manip record-grasp marker --hand barrett --goal-region 0.004,0.02,0.05 \
           --runs-dir "$runs" -q ;;
  esac
  # the tactile objects' goal regions, measured with the trial's own goal grasp; the most
  # tolerant grasp becomes the goal grasp (a grasp that tolerates no tried error keeps
  # the default region, and the command says so)
  case " $TACTILE " in
    *" $name "*)
      manip record-grasp "$name" --hand barrett --goal-region auto --runs-dir "$runs" -q || \
        echo "$name: no Barrett grasp tolerated a measured pose error; default goal region" ;;
  esac
  # whose tolerated errors are no box (docs/tactile.md, "Goal regions"): the goal grasp
  # tried on a grid of errors, the set it holds becomes its region (~10 min each)
  case "$name" in
    box|cup|drill|pitcher|bottle)
      manip record-grasp "$name" --hand barrett --goal-region map --runs-dir "$runs" -q ;;
    # the mug's and the tea cup's wall pinches hold at yaw errors up to π (a round body, the
    # handle clear of the pinch): yaw tried to 3 rad alone and over ±π on the grid (~8 min;
    # tried only to ±0.75 rad, the tea cup's set held at every yaw tried, docs/tactile.md);
    # the tea cup's on a grid twice as fine in x and y (4 mm steps, ~10 min on 2 workers):
    # the band it holds is 1-2 steps of 8 mm across, too coarse for its own judge
    mug|teacup)
      if [[ "$name" == teacup ]]; then cells=17x17x13; else cells=9x9x13; fi
      manip record-grasp "$name" --hand barrett --goal-region map \
        --set record_grasp.error_theta_max=3.0 --set record_grasp.error_set_cells="$cells" \
        --runs-dir "$runs" -q ;;
    cooler)
      manip record-grasp "$name" --hand barrett --goal-region map \
        --set record_grasp.error_set_cells=7x7x7 --runs-dir "$runs" -q ;;
  esac
done
rm -rf "$runs"
