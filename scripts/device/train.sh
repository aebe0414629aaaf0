#!/usr/bin/env bash
# Device call 2: wait for the background datagen, then train VGN on the GPU; the checkpoint,
# curves and logs come back through $OUT.
set -u
. scripts/device/setup.sh
while [ ! -f /root/data/done ] && [ "$SECONDS" -lt "${WAIT_S:-240}" ]; do sleep 5; done
pkill -f "nbv_mj.cli datagen" 2>/dev/null  # past the wait, train on what exists (shards are whole)
sleep 2
tail -c 400 /root/data/packed.log; tail -c 400 /root/data/pile.log
python3 -m nbv_mj.cli train --data /root/data/packed --data /root/data/pile --epochs "${EPOCHS:-80}" \
  --out "$OUT/vgn.pt" --device cuda --batch-size 32 --time-limit "${TRAIN_S:-300}" 2>&1 | tee "$OUT/train.log" | tail -25
cp /root/data/packed/manifest.json "$OUT/packed_manifest.json"; cp /root/data/pile/manifest.json "$OUT/pile_manifest.json"
tail -c 2000 /root/data/packed.log > "$OUT/datagen_packed.log"; tail -c 2000 /root/data/pile.log > "$OUT/datagen_pile.log"
