#!/usr/bin/env bash
# On the GPU device machine: unpack the carried dataset parts (.dev/data*/part-*) and train VGN
# on the GPU; the checkpoint, its curves and the log come back through $OUT.
set -u
export PYTHONPATH=$PWD PYTHONUNBUFFERED=1
[ -e nbv_mj/kernels ] || ln -s ../kernels nbv_mj/kernels
[ -e nbv_mj/assets ] || ln -s ../assets nbv_mj/assets
mkdir -p /root/data && cp .dev/data*/part-* /root/data/ 2>/dev/null
(cd /root/data && cat part-* | tar xf -) || exit 1
dirs=$(for d in /root/data/*/; do printf -- "--data %s " "$d"; done)
python3 -m nbv_mj.cli train $dirs --epochs "${EPOCHS:-200}" --out "$OUT/vgn.pt" --device cuda \
  --batch-size 32 --time-limit "${TRAIN_S:-300}" 2>&1 | tee "$OUT/train.log" | tail -30
