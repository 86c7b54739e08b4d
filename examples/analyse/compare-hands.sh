#!/usr/bin/env bash
# Compare the parallel-jaw and Barrett hands at recording grasps on two built-in objects,
# with manip's own commands, and keep the report `manip analyse` writes of it as
# docs/examples/compare-hands.md (figures in docs/examples/compare-hands_files/).
#
#   bash examples/analyse/compare-hands.sh [SAMPLES]     # default 30 grasps per run
#
# The runs are made in a scratch folder (record-grasp writes grasps/<object>.toml in
# the working folder), so the repository's grasp databases are left as they are.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
samples="${1:-30}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"

for object in box can; do
  for hand in parallel-jaw barrett; do
    manip record-grasp "$object" --hand "$hand" --sample "$samples" --verify --seed 1 -q
  done
done

manip analyse runs --report compare-hands.md -q
mkdir -p "$repo/docs/examples"
rm -rf "$repo/docs/examples/compare-hands_files"
cp -r compare-hands.md compare-hands_files "$repo/docs/examples/"
echo "wrote $repo/docs/examples/compare-hands.md"
