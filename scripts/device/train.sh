#!/usr/bin/env bash
# On the GPU device machine, after scripts/device/datagen.sh on the same warm machine: train
# VGN on /root/data's fit folders, validated on its held-out-object folders, once per line of
# VARIANTS (NAME and extra `nbv-mj train` arguments, e.g. `--init assets/weights/vgn.pt` for a
# fine-tune), side by side on the GPU for TRAIN_S seconds each; then calibrate each result and
# the shipped weights on the held-out folders. $OUT gets at most 8 files: one checkpoint per
# variant, results.tgz (curves, logs, calibrations) and the data as data_*.tgz parts of at most
# 15 MB, so the labels come back too.
set -u
. scripts/device/setup.sh
fit=$(for d in /root/data/*_fit*/; do printf -- "--data %s " "$d"; done)
val=$(for d in /root/data/*_heldout/; do printf -- "--val-data %s " "$d"; done)
mkdir -p /root/ckpt /root/results
VARIANTS=${VARIANTS:-"scratch
finetune --init assets/weights/vgn.pt"}
names=()
while read -r name args; do
  [ -n "$name" ] || continue
  names+=("$name")
  # shellcheck disable=SC2086
  python3 -m nbv_mj.cli train $fit $val --epochs "${EPOCHS:-400}" --out "/root/ckpt/vgn_$name.pt" \
    --device cuda --batch-size "${BATCH:-32}" --time-limit "${TRAIN_S:-360}" $args \
    > "/root/results/train_$name.log" 2>&1 &
done <<< "$VARIANTS"
wait
for name in "${names[@]}" shipped; do
  ckpt=/root/ckpt/vgn_$name.pt; [ "$name" = shipped ] && ckpt=shipped
  # shellcheck disable=SC2086
  python3 -m nbv_mj.cli calibrate --checkpoint "$ckpt" $(for d in /root/data/*_heldout/; do printf -- "--data %s " "$d"; done) \
    --out "/root/results/calibration_$name" --device cuda > "/root/results/calibrate_$name.log" 2>&1
done
for name in "${names[@]}"; do
  cp /root/ckpt/vgn_$name.pt "$OUT/"
  cp /root/ckpt/vgn_$name.curves.json /root/ckpt/vgn_$name.curves.png /root/results/ 2>/dev/null
  tail -3 "/root/results/train_$name.log"
done
tail -n 4 /root/results/calibrate_*.log
tar czf "$OUT/results.tgz" -C /root results
tar czf - -C /root data | split -b 15M -d - "$OUT/data_" && for f in "$OUT"/data_*; do mv "$f" "$f.tgz"; done
ls -la "$OUT"
