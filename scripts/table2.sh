#!/usr/bin/env bash
# Paper Table II in simulation: every policy on the same N seeded packed scenes of the test
# split, then the report. Each run is resumable (re-running this script skips finished
# trials), and the wall time of each policy goes to $OUT_DIR/timing.txt.
# Usage: scripts/table2.sh [TRIALS=400] [WORKERS=2] [OUT_DIR=docs/results/table2]
set -euo pipefail
TRIALS=${1:-400}
WORKERS=${2:-2}
OUT_DIR=${3:-docs/results/table2}
NBV=${NBV:-.venv/bin/nbv-mj}
export MUJOCO_GL=${MUJOCO_GL:-egl}
mkdir -p "$OUT_DIR"
for policy in initial-view top-view top-trajectory nbv; do
  start=$(date +%s)
  "$NBV" run --policy "$policy" --scene packed --trials "$TRIALS" --seed 0 --workers "$WORKERS" \
    --out "$OUT_DIR/$policy.jsonl"
  echo "$policy $TRIALS trials, $WORKERS workers: $(( $(date +%s) - start )) s on $(nproc) cores" \
    | tee -a "$OUT_DIR/timing.txt"
done
"$NBV" report "$OUT_DIR"/{initial-view,top-view,top-trajectory,nbv}.jsonl --out "$OUT_DIR"
