#!/usr/bin/env bash
# On the GPU device machine: unpack the carried dataset parts (.dev/data*/part-*.tar) into
# /root/data, then, unless UNPACK_ONLY=1, train VGN on the GPU; the checkpoint, its curves and
# the log come back through $OUT. A dataset larger than one call's 64 MiB carry arrives in two
# calls on the same warm machine: the first with UNPACK_ONLY=1, the second trains. TRAIN_ARGS
# adds options, e.g. "--init assets/weights/vgn.pt --lr 1e-4" to fine-tune the shipped weights.
set -u
export PYTHONPATH=$PWD PYTHONUNBUFFERED=1
[ -e nbv_mj/kernels ] || ln -s ../kernels nbv_mj/kernels
[ -e nbv_mj/assets ] || ln -s ../assets nbv_mj/assets
mkdir -p /root/data
for part in .dev/data*/part-*.tar; do
  [ -e "$part" ] && tar xf "$part" -C /root/data
done
ls /root/data
[ "${UNPACK_ONLY:-0}" = 1 ] && exit 0
dirs=$(for d in /root/data/*/; do printf -- "--data %s " "$d"; done)
python3 -m nbv_mj.cli train $dirs --epochs "${EPOCHS:-400}" --out "$OUT/vgn.pt" --device cuda \
  --batch-size 32 --time-limit "${TRAIN_S:-300}" --quality-sigma "${QUALITY_SIGMA:-1}" \
  --lr-schedule "${LR_SCHEDULE:-constant}" ${TRAIN_ARGS:-} 2>&1 \
  | tee "$OUT/train.log" | tail -30
