"""Quick experiment: no plan = pre-grasp in collision (approach executed), with/without hand check."""
import json, sys, os, collections, time
os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np, mujoco
import torch; torch.set_num_threads(1)
from nbv_mj.experiments import runner, episode
from nbv_mj.experiments.protocol import policy_config
from nbv_mj.sim import simulation

policy, protocol, start, n, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
overrides = sys.argv[6:]
class PregraspChecker(simulation.ApproachChecker):
    def __call__(self, approach_q):
        q = np.atleast_2d(approach_q)[0]
        self.data.qpos[self._arm] = q
        mujoco.mj_forward(self.sim.model, self.data)
        return self.sim.contacts_between(self.sim.robot_geoms, self.with_target, self.depth, self.data) == 0
episode.ApproachChecker = PregraspChecker
config = policy_config(protocol, overrides)
spec = runner.RunSpec(policy, "packed", "vgn:packed/test", 1000, None, config.to_dict(), protocol)
runner._init_worker(spec)
with open(out, "w") as f:
    for t in range(start, start + n):
        r = runner.run_trial(t)
        f.write(json.dumps(r) + "\n"); f.flush()
