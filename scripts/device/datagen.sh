#!/usr/bin/env bash
# On the GPU device machine (16 cores; ../shared/docs/device.md), after scripts/device/setup.sh
# has installed the carried wheels: generate VGN-object grasp data into /root/data until
# DATAGEN_S seconds have passed (SIGINT keeps every finished scene; a second call on the same
# warm machine resumes). OBJECTS is a folder holding vgn/packed/train and vgn/pile/train (copied
# there from a carried .dev/objects), CACHE the processed-mesh cache (a carried copy of
# ~/.cache/nbv_mj/objects: a cold cache costs minutes of CoACD on first use).
# Each line of SPECS: NAME SCENE OBJECTS WORKERS SEED GRASPS.
set -u
. scripts/device/setup.sh
export NBV_MJ_SHARED_OBJECTS=${OBJECTS:-/root/objects} NBV_MJ_CACHE_DIR=${CACHE:-/root/cache}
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
for f in /root/datagen_*.log; do echo "== $f"; tail -c 600 "$f"; echo; done
python3 -m nbv_mj.cli data /root/data/*/
du -sh /root/data/*
