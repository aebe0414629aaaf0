#!/usr/bin/env bash
# The paper's Table II on its objects (vgn:packed/test) under both protocols, then the window
# sweep (paper Fig. 5) under reference. Resumable; wall times in each folder's timing.txt.
# Usage: scripts/table2.sh [TRIALS=400] [WORKERS=2] [OUT_DIR=docs/results] [SWEEP_TRIALS=200]
# SEED (default 1000, the seed of the committed runs) seeds every run.
set -euo pipefail
TRIALS=${1:-400} WORKERS=${2:-2} OUT=${3:-docs/results} SWEEP_TRIALS=${4:-200}
export SEED=${SEED:-1000}
NBV=${NBV:-.venv/bin/nbv-mj}
export MUJOCO_GL=${MUJOCO_GL:-egl}
for protocol in reference unfiltered; do
  PROTOCOL=$protocol OBJECTS=vgn:packed/test scripts/compare_policies.sh packed "$TRIALS" "$WORKERS" \
    "$OUT/table2_vgn_$protocol"
done
start=$(date +%s)
"$NBV" sweep --protocol reference --objects vgn:packed/test --param window --values 4,8,12,16,20 \
  --trials "$SWEEP_TRIALS" --seed "$SEED" --workers "$WORKERS" --out "$OUT/sweep_window_reference"
echo "window sweep, $SWEEP_TRIALS trials per value, $WORKERS workers: $(( $(date +%s) - start )) s" \
  | tee -a "$OUT/sweep_window_reference/timing.txt"
