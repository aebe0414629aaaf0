#!/usr/bin/env bash
# Device call 1: GPU kernel tests and benches, VGN GPU bench, while grasp data generates on the
# CPU cores in the background (setsid, so it outlives this call; data in /root/data).
set -u
. scripts/device/setup.sh
mkdir -p /root/data "$OUT"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt"
if [ ! -f /root/data/started ]; then
  touch /root/data/started
  setsid bash -c "python3 -m nbv_mj.cli datagen --scene packed --grasps ${PACKED:-260000} --workers 14 \
      --out /root/data/packed > /root/data/packed.log 2>&1; \
    python3 -m nbv_mj.cli datagen --scene pile --grasps ${PILE:-260000} --workers 14 \
      --out /root/data/pile > /root/data/pile.log 2>&1; touch /root/data/done" < /dev/null > /dev/null 2>&1 &
fi
python3 -m pytest tests/test_kernels_cuda.py tests/test_vgn_network.py -q -rs -p no:cacheprovider 2>&1 | tail -15 > "$OUT/cuda_tests.txt"
python3 bench/bench_kernels.py --device cuda --repeat 50 > "$OUT/bench_kernels_cuda.txt" 2>&1
python3 bench/bench_kernels.py --device cuda --repeat 50 --json > "$OUT/bench_kernels_cuda.jsonl" 2>/dev/null
python3 bench/bench_vgn.py > "$OUT/bench_vgn_cuda.txt" 2>&1
cat "$OUT/cuda_tests.txt" "$OUT/bench_kernels_cuda.txt" "$OUT/bench_vgn_cuda.txt"
tail -c 600 /root/data/packed.log
