#!/usr/bin/env bash
# Paper Table III in simulation: scripts/compare_policies.sh on each fixed scene of
# assets/scenes/ (small pose randomization per trial). Resumable.
# Usage: scripts/fixed_scenes.sh [TRIALS=20] [WORKERS=2] [OUT_DIR=docs/results/scenes]
set -euo pipefail
for scene in assets/scenes/*.yaml; do
  scripts/compare_policies.sh "$scene" "${1:-20}" "${2:-2}" "${3:-docs/results/scenes}/$(basename "$scene" .yaml)"
done
