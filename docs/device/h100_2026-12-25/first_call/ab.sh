# On the device: this tree's update against HEAD~1's (the three IK/table files swapped in), alternating.
# .dev/base/ held 4e95812's nbv_mj/robot/{ik,grasp_execution,table_clearance}.py, .dev/new/ ac94d42's.
set -u
. scripts/device/setup.sh
EP=out/bench/update_episode_seed1_4d7f75b8da73.npz
for i in 1 2; do
  cp -r .dev/new/nbv_mj/. nbv_mj/
  python3 bench/bench_update.py --device cuda --repeat 10 --episode $EP > $OUT/ab_new_$i.txt 2>&1
  cp -r .dev/base/nbv_mj/. nbv_mj/
  python3 bench/bench_update.py --device cuda --repeat 10 --episode $EP > $OUT/ab_base_$i.txt 2>&1
done
cp -r .dev/new/nbv_mj/. nbv_mj/
# run as .dev/prof/prof_update.py, a scratch script with the logic later committed as scripts/profile_update.py
timeout 120 python3 scripts/profile_update.py cuda $EP > $OUT/prof_cuda.txt 2>&1
grep -h "update_" $OUT/ab_*.txt
head -60 $OUT/prof_cuda.txt | tail -50
