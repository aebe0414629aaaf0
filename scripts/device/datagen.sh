#!/usr/bin/env bash
# On the GPU device machine (16 cores): install the carried wheels (.dev/whl, .dev/gl; no Warp,
# so datagen fuses with its numpy TSDF), then generate packed and pile grasp data into
# /root/data side by side until DATAGEN_S seconds have passed (SIGINT keeps every finished
# scene). A later scripts/device/train.sh call on the same warm machine trains on it.
set -u
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
  --target /tmp/site .dev/whl/*.whl
for f in .dev/gl/*.deb; do dpkg -x "$f" /; done
ldconfig
export PYTHONPATH=/tmp/site:$PWD MUJOCO_GL=egl PYTHONUNBUFFERED=1
[ -e nbv_mj/kernels ] || ln -s ../kernels nbv_mj/kernels
[ -e nbv_mj/assets ] || ln -s ../assets nbv_mj/assets
mkdir -p /root/data
seconds=${DATAGEN_S:-520} seed=${SEED:-300}
for spec in "packed ${PACKED_WORKERS:-10}" "pile ${PILE_WORKERS:-6}"; do
  set -- $spec
  timeout -s INT "$seconds" python3 -m nbv_mj.cli datagen --scene "$1" --grasps 5000000 \
    --workers "$2" --tsdf numpy --seed "$seed" --out "/root/data/dev_$1_s$seed" \
    > "$OUT/datagen_$1.log" 2>&1 &
done
wait
for f in "$OUT"/datagen_*.log; do echo "== $f"; tail -c 700 "$f"; echo; done
du -sh /root/data/*
