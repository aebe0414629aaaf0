cd /work/main
for i in 1 2 3; do
  echo "=== base 4e95812 pass $i"; (cd /work/base && PYTHONPATH=/work/base MUJOCO_GL=egl /work/main/.venv/bin/python bench/bench_update.py --repeat 5 --episode /work/main/out/bench/update_episode_seed1_4d7f75b8da73.npz 2>&1 | grep update_)
  echo "=== tree pass $i"; (PYTHONPATH=/work/main MUJOCO_GL=egl .venv/bin/python bench/bench_update.py --repeat 5 --episode out/bench/update_episode_seed1_4d7f75b8da73.npz 2>&1 | grep update_)
done
