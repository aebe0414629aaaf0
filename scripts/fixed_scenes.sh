#!/usr/bin/env bash
# Paper Table III in simulation: the four fixed scenes of assets/scenes/ (small pose
# randomization per trial), every policy, N trials each; then one report per scene.
# Resumable like scripts/table2.sh. Usage: scripts/fixed_scenes.sh [TRIALS=20] [WORKERS=2] [OUT_DIR]
set -euo pipefail
TRIALS=${1:-20}
WORKERS=${2:-2}
OUT_DIR=${3:-docs/results/scenes}
NBV=${NBV:-.venv/bin/nbv-mj}
export MUJOCO_GL=${MUJOCO_GL:-egl}
for scene in assets/scenes/*.yaml; do
  name=$(basename "$scene" .yaml)
  mkdir -p "$OUT_DIR/$name"
  for policy in initial-view top-view top-trajectory nbv; do
    "$NBV" run --policy "$policy" --scene "$scene" --trials "$TRIALS" --seed 0 --workers "$WORKERS" \
      --out "$OUT_DIR/$name/$policy.jsonl"
  done
  "$NBV" report "$OUT_DIR/$name"/{initial-view,top-view,top-trajectory,nbv}.jsonl --out "$OUT_DIR/$name"
done
