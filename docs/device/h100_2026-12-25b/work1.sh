# Session 29, first work call: the pool's start, worker by worker, with the warm-up of before
# (Warp's start inside the build lock) and the tree's (outside it), 2 and 14 workers.
set -u
. scripts/device/setup.sh
export NBV_MJ_SHARED_OBJECTS=/root/objects NBV_MJ_CACHE_DIR=/root/cache
nvidia-smi -L > $OUT/gpu.txt; nproc >> $OUT/gpu.txt; lscpu | grep -i "model name" >> $OUT/gpu.txt
P=docs/device/h100_2026-12-25b/pool_timeline.py
for v in ${VARIANTS:-old new}; do for w in ${WORKERS:-2 14}; do
  NBV_PROBE_WARM=$v timeout 170 python3 $P pile vgn:pile/train $w 8 >> $OUT/timeline.jsonl 2>> $OUT/timeline.err
  echo "rc $? $v $w"; tail -1 $OUT/timeline.jsonl | cut -c1-700
done; done
