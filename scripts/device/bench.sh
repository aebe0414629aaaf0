#!/usr/bin/env bash
# On the GPU device machine: CUDA tests, the kernel bench and the VGN bench; results to $OUT.
set -u
. scripts/device/setup.sh
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt"
python3 -m pytest tests/test_kernels_cuda.py tests/test_network.py tests/test_checkpoint.py -q -rs -p no:cacheprovider > "$OUT/cuda_tests.txt" 2>&1
python3 bench/bench_kernels.py --device cuda --repeat 50 > "$OUT/bench_kernels_cuda.txt" 2>&1
python3 bench/bench_vgn.py > "$OUT/bench_vgn_cuda.txt" 2>&1
tail -5 "$OUT/cuda_tests.txt"; cat "$OUT/gpu.txt" "$OUT/bench_kernels_cuda.txt" "$OUT/bench_vgn_cuda.txt"
