"""E: hand check on the joint path to the pre-grasp only (approach not checked)."""
import json, sys, os
os.environ.setdefault("MUJOCO_GL", "egl")
import torch; torch.set_num_threads(1)
from nbv_mj.experiments import runner
from nbv_mj.experiments.protocol import policy_config
from nbv_mj.policies import selection
policy, protocol, start, n, out, mode = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5], sys.argv[6]
overrides = sys.argv[7:]
if mode == "E":
    selection.GraspSelector.hand_blocked = lambda self, T: False
config = policy_config(protocol, overrides)
spec = runner.RunSpec(policy, "packed", "vgn:packed/test", 1000, None, config.to_dict(), protocol)
runner._init_worker(spec)
with open(out, "w") as f:
    for t in range(start, start + n):
        f.write(json.dumps(runner.run_trial(t)) + "\n"); f.flush()
