set -u
. scripts/device/setup.sh
EP=out/bench/update_episode_seed1_4d7f75b8da73.npz
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > $OUT/gpu.txt 2>&1
lscpu | grep -E "Model name|^CPU\(s\)|Thread" >> $OUT/gpu.txt
timeout 120 python3 .dev/probe/probe.py $EP > $OUT/probe_A.txt 2>&1
for i in 1 2; do for v in A B; do
  cp -r .dev/var/$v/. ./
  echo "=== variant $v pass $i" >> $OUT/ab.txt
  timeout 100 python3 bench/bench_update.py --device cuda --repeat 10 --episode $EP 2>&1 | grep update_ >> $OUT/ab.txt
done; done
cp -r .dev/var/B/. ./
timeout 120 python3 .dev/probe/probe.py $EP > $OUT/probe_B.txt 2>&1
timeout 150 python3 -m pytest tests/test_graphed.py tests/test_update_cuda.py tests/test_kernels_cuda.py -q -rs -p no:cacheprovider > $OUT/cuda_tests_B.txt 2>&1
cat $OUT/probe_A.txt | grep -v Module | tail -14; grep -E "===|update_total|update_vgn" $OUT/ab.txt | grep -v "device=cpu"; tail -2 $OUT/cuda_tests_B.txt
