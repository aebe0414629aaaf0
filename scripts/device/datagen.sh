#!/usr/bin/env bash
# On the GPU device machine (16 cores; ../shared/docs/device.md): install the carried wheels
# (.dev/whl, .dev/gl; no Warp, so datagen fuses with its numpy TSDF), then generate VGN-object
# grasp data into /root/data until DATAGEN_S seconds have passed (SIGINT keeps every finished
# scene; a second call on the same warm machine resumes). The VGN object sets travel in
# .dev/objects/vgn (a copy of ../shared/objects/vgn's packed/train and pile/train).
# Each line of SPECS: NAME SCENE OBJECTS WORKERS SEED GRASPS.
set -u
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
  --target /tmp/site .dev/whl/*.whl
for f in .dev/gl/*.deb; do dpkg -x "$f" /; done
ldconfig
export PYTHONPATH=/tmp/site:$PWD MUJOCO_GL=egl PYTHONUNBUFFERED=1 NBV_MJ_SHARED_OBJECTS=$PWD/.dev/objects
[ -e nbv_mj/kernels ] || ln -s ../kernels nbv_mj/kernels
[ -e nbv_mj/assets ] || ln -s ../assets nbv_mj/assets
mkdir -p /root/data
SPECS=${SPECS:-"vgn_packed_heldout packed vgn:packed/train@heldout 1 0 24000
vgn_pile_heldout pile vgn:pile/train@heldout 1 0 24000
dev_vgn_packed_fit_s100 packed vgn:packed/train@fit 7 100 5000000
dev_vgn_pile_fit_s100 pile vgn:pile/train@fit 7 100 5000000"}
while read -r name scene objects workers seed grasps; do
  [ -n "$name" ] || continue
  timeout -s INT "${DATAGEN_S:-500}" python3 -m nbv_mj.cli datagen --scene "$scene" --objects "$objects" \
    --grasps "$grasps" --workers "$workers" --tsdf numpy --seed "$seed" --out "/root/data/$name" \
    > "/root/datagen_$name.log" 2>&1 &
done <<< "$SPECS"
wait
for f in /root/datagen_*.log; do echo "== $f"; tail -c 400 "$f"; echo; done
python3 -c "
from nbv_mj.training.dataset import dataset_counts
import glob, json
for r in dataset_counts(sorted(glob.glob('/root/data/*/'))):
    print(json.dumps({k: v for k, v in r.items() if k != 'dirs'}))"
du -sh /root/data/*
