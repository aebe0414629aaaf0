# Session 29, later work calls: the datagen bench on pile scenes of VGN's meshes, 2 and 14
# workers at 8 and 24 scenes a worker, in one call (the tree's warm-up). $1 names the output.
set -u
. scripts/device/setup.sh
export NBV_MJ_SHARED_OBJECTS=/root/objects NBV_MJ_CACHE_DIR=/root/cache
timeout 560 python3 bench/bench_datagen.py --scenes 1 --kinds pile --objects vgn:packed/train \
  --pile-objects vgn:pile/train --workers 2 14 --pool-scenes 8 24 --json > $OUT/$1.json 2> $OUT/$1.err
echo "rc $?"; grep -h pool $OUT/$1.json | cut -c1-200
