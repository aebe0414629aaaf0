#!/usr/bin/env bash
# Choose the policies' VGN detection threshold on scenes of the *training* objects (the test
# objects of Table II stay unseen; OBJECTS, default `vgn:packed/train@fit`, the shipped weights'
# packed training objects, names the set): top-view, N packed scenes, seed 1000, one run per threshold,
# then SR / FR / AR per threshold. The rule (docs/results/README.md, "Detection threshold", since
# session 24): the threshold with the highest SR in this run, the higher one on a tie. It sets the
# default 0.6 (PolicyConfig.detection.threshold) for the shipped fifth weights
# (docs/results/detection_threshold_v5/); the former rule (held-out precision as if balanced >= 80 %)
# kept 0.8.
# Resumable.
# Usage: scripts/detection_threshold.sh [TRIALS=100] [WORKERS=2] [OUT_DIR=docs/results/detection_threshold_v3] [RUN_ARGS...]
# RUN_ARGS go to every `nbv-mj run`, e.g. `--set detection.nms_window=1`. The runs are --protocol
# unfiltered (the threshold is our own setting; the reference protocol fixes it at 0.9).
set -euo pipefail
TRIALS=${1:-100} WORKERS=${2:-2} OUT_DIR=${3:-docs/results/detection_threshold_v3}
shift $(( $# < 3 ? $# : 3 ))
NBV=${NBV:-.venv/bin/nbv-mj}
export MUJOCO_GL=${MUJOCO_GL:-egl}
for q in 0.5 0.6 0.7 0.8 0.9; do
  "$NBV" run --protocol unfiltered --policy top-view --scene packed --objects "${OBJECTS:-vgn:packed/train@fit}" --trials "$TRIALS" --seed 1000 \
    --workers "$WORKERS" --set detection.threshold=$q "$@" --out "$OUT_DIR/q$q/top-view.jsonl"
  "$NBV" report "$OUT_DIR/q$q/top-view.jsonl" --out "$OUT_DIR/q$q" > /dev/null
done
"$NBV" compare thresholds "$OUT_DIR"/q* | tee "$OUT_DIR/table.md"
