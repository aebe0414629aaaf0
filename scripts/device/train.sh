#!/usr/bin/env bash
# On the GPU device machine, after scripts/device/datagen.sh on the same warm machine: train
# VGN on /root/data's fit folders, validated on its held-out-object folders, once per input
# mapping in MAPPINGS, side by side on the GPU, for TRAIN_S seconds each. The checkpoints,
# curves and logs come back through $OUT (8 files at most: two mappings fill it).
set -u
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
[ -e nbv_mj/kernels ] || ln -s ../kernels nbv_mj/kernels
[ -e nbv_mj/assets ] || ln -s ../assets nbv_mj/assets
fit=$(for d in /root/data/*_fit*/; do printf -- "--data %s " "$d"; done)
val=$(for d in /root/data/*_heldout/; do printf -- "--val-data %s " "$d"; done)
mkdir -p /root/ckpt
for mapping in ${MAPPINGS:-observed narrow_band}; do
  python3 -m nbv_mj.cli train $fit $val --epochs "${EPOCHS:-400}" --out "/root/ckpt/vgn_$mapping.pt" \
    --device cuda --batch-size 32 --time-limit "${TRAIN_S:-400}" --input-mapping "$mapping" \
    --shift-z 7 ${TRAIN_ARGS:-} > "$OUT/train_$mapping.log" 2>&1 &
done
wait
for mapping in ${MAPPINGS:-observed narrow_band}; do
  cp /root/ckpt/vgn_$mapping.pt /root/ckpt/vgn_$mapping.curves.json /root/ckpt/vgn_$mapping.curves.png "$OUT/"
  tail -4 "$OUT/train_$mapping.log"
done
