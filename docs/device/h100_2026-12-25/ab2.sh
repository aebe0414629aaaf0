# On the device: five variants of the update (A 4e95812, B ac94d42 the IK, C + overlapped gains,
# D + pinned readbacks, E + pinned depth upload = this tree), alternating, then the full script on E.
# .dev/var/<V>/ held each variant's copies of the changed files (nbv_mj/robot/{ik,grasp_execution,
# table_clearance}.py, nbv_mj/grasping/{graphed,detection}.py, nbv_mj/policies/policy.py, kernels/
# {_checks,hand_clearance,information_gain,_readback}.py): `git show <commit>:<file>` of 4e95812 (A),
# ac94d42 (B), 02f7f52 (C) and 6480b4c (D); E was D with a pinned staging buffer in DepthUpload.
set -u
. scripts/device/setup.sh
EP=out/bench/update_episode_seed1_4d7f75b8da73.npz
for i in 1 2; do for v in A B C D E; do
  cp -r .dev/var/$v/. ./
  echo "=== variant $v pass $i" >> $OUT/ab.txt
  python3 bench/bench_update.py --device cuda --repeat 10 --episode $EP 2>&1 | grep update_ >> $OUT/ab.txt
done; done
cp -r .dev/var/E/. ./
EPISODE=$EP bash scripts/device/bench_update.sh > /dev/null 2>&1
# run as .dev/prof/prof_update.py, a scratch script with the logic later committed as scripts/profile_update.py
timeout 90 python3 scripts/profile_update.py cuda $EP > $OUT/prof_cuda.txt 2>&1
grep -E "===|update_total|update_select|update_ig|update_vgn|update_tsdf|agree|matches" $OUT/ab.txt | grep -v "device=cpu" 
tail -8 $OUT/gpu.txt; tail -3 $OUT/cuda_tests.txt; grep update_ $OUT/bench_update_cuda.txt
