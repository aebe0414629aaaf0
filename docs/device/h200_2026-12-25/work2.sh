set -u
. scripts/device/setup.sh
export NBV_MJ_SHARED_OBJECTS=/root/objects NBV_MJ_CACHE_DIR=/root/cache
# pile scenes of VGN's meshes: the 2- and 14-worker pools at 24 scenes a worker, then at 8
for n in 24 8; do
  timeout $((n == 24 ? 330 : 200)) python3 bench/bench_datagen.py --scenes 1 --kinds pile --objects vgn:packed/train \
    --pile-objects vgn:pile/train --workers 2 14 --pool-scenes $n --json > $OUT/bench_datagen_pile_$n.json 2> $OUT/bench_datagen_pile_$n.err
  echo "rc $? pool $n"; grep -h pool $OUT/bench_datagen_pile_$n.json | cut -c1-260
done
