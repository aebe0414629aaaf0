"""Diagnose 'grasp approach in collision': which geoms, which approach step, how deep; and what
happens if the approach is executed anyway (the reference rule)."""
import json, sys, os
os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np, mujoco
import torch; torch.set_num_threads(1)
from nbv_mj.experiments import runner, episode
from nbv_mj.experiments.protocol import policy_config
from nbv_mj.sim import simulation
from nbv_mj.robot import grasp_execution as ge

policy, src, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
overrides = sys.argv[4:]
recs = [json.loads(l) for l in open(src).readlines()[1:]]
trials = [r["trial"] for r in recs if r["outcome"] == "no_motion_plan"][:n]
config = policy_config("reference", overrides)
spec = runner.RunSpec(policy, "packed", "vgn:packed/test", 1000, None, config.to_dict(), "reference")
runner._init_worker(spec)
orig_call = simulation.ApproachChecker.__call__
log = {}
def call(self, approach_q):
    qs = np.atleast_2d(approach_q); m = self.sim.model; hits = []
    for k, q in enumerate(qs):
        self.data.qpos[self._arm] = q
        mujoco.mj_forward(m, self.data)
        blocked = self.obstacles if k == len(qs) - 1 else self.with_target
        a, b = set(self.sim.robot_geoms.tolist()), set(blocked.tolist())
        for c in self.data.contact[: self.data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if c.dist < -self.depth and ((g1 in a and g2 in b) or (g1 in b and g2 in a)):
                r, o = (g1, g2) if g1 in a else (g2, g1)
                hits.append((k, m.body(m.geom_bodyid[r]).name, m.body(m.geom_bodyid[o]).name, round(float(c.dist), 4)))
    log["hits"] = hits
    log["n"] = len(qs)
    return True  # execute anyway
simulation.ApproachChecker.__call__ = call
episode.ApproachChecker = simulation.ApproachChecker
for t in trials:
    log.clear()
    r = runner.run_trial(t)
    hits = log.get("hits", [])
    steps = sorted({h[0] for h in hits}); bodies = sorted({(h[1], h[2]) for h in hits})
    deep = min([h[3] for h in hits], default=0)
    print(json.dumps({"trial": t, "outcome": r["outcome"], "reason": r["reason"][:40], "steps": steps, "of": log.get("n"),
                      "pairs": bodies[:6], "deepest": deep}), flush=True)
