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
# One datagen run per line of SPECS: NAME SCENE WORKERS SEED [DATAGEN ARGS...], e.g. a line
# "hollow_pile pile 4 301 --hollow-scale-range 1.4 2.0". The default is one packed and one
# pile run on all 16 cores.
SPECS=${SPECS:-"dev_packed_s$seed packed ${PACKED_WORKERS:-10} $seed
dev_pile_s$seed pile ${PILE_WORKERS:-6} $seed"}
while read -r name scene workers run_seed extra; do
  [ -n "$name" ] || continue
  timeout -s INT "$seconds" python3 -m nbv_mj.cli datagen --scene "$scene" --grasps 5000000 \
    --workers "$workers" --tsdf numpy --seed "$run_seed" $extra --out "/root/data/$name" \
    > "$OUT/datagen_$name.log" 2>&1 &
done <<< "$SPECS"
wait
for f in "$OUT"/datagen_*.log; do echo "== $f"; tail -c 700 "$f"; echo; done
du -sh /root/data/*
