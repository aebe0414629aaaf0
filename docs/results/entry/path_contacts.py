"""Where the arm, moving straight in joint space from its last view to the chosen pre-grasp
(the motion before the entry), first and most deeply enters the true scene by more than 1 mm,
and what the policy's TSDF held at that contact point: (value in truncation units, weight).

A diagnostic kept with its output (path_contacts.txt), run from the repository root:
  MUJOCO_GL=egl .venv/bin/python docs/results/entry/path_contacts.py RUN.jsonl TRIAL,TRIAL,...
"""
import json, sys
import numpy as np, torch, mujoco
sys.path.insert(0, "scripts")
from pathlib import Path
from _rerun import read_run
from nbv_mj.grasping.detection import VGN
from nbv_mj.kernels.warm import warm_up
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.experiments.trial import run_posed_trial
from nbv_mj.experiments.protocol import AcceptanceCounter
from nbv_mj.policies.loop import EpisodeObserver
from nbv_mj.robot import panda
from nbv_mj.geometry import invert

class Probe(EpisodeObserver):
    def started(self, robot, start):
        self.robot, self.start = robot, start
    def updated(self, frame, decision):
        if decision.action != "grasp": return
        sim = self.robot.sim; m = sim.model
        d = mujoco.MjData(m); d.qpos[:] = sim.data.qpos
        for j in panda.FINGER_JOINTS: d.qpos[m.joint(j).qposadr[0]] = panda.FINGER_MAX
        arm = panda.arm_qpos_ids(m)
        q0 = self.robot.joint_state().position; q1 = decision.grasp.plan.pregrasp_q
        robot_geoms = set(sim.robot_geoms.tolist())
        tsdf = decision.trace._map; vals, w = tsdf.values, tsdf.weights
        Tinv = invert(self.start.T_base_task)
        first = None; deepest = (0, None)
        n = int(np.ceil(np.abs(q1 - q0).max() / 0.005)) + 1
        for s in np.linspace(0, 1, n):
            d.qpos[arm] = q0 + s * (q1 - q0); mujoco.mj_forward(m, d)
            for c in d.contact[:d.ncon]:
                g1, g2 = int(c.geom1), int(c.geom2)
                if (g1 in robot_geoms) != (g2 in robot_geoms) and c.dist < -0.001:
                    ours, other = (g1, g2) if g1 in robot_geoms else (g2, g1)
                    p = Tinv[:3, :3] @ c.pos + Tinv[:3, 3]
                    idx = np.floor(p / tsdf.voxel_size).astype(int)
                    inside = bool(np.all(idx >= 0) and np.all(idx < vals.shape[0]))
                    rec = dict(s=round(float(s), 3), ours=m.body(m.geom_bodyid[ours]).name, other=m.body(m.geom_bodyid[other]).name,
                               dist=round(float(c.dist), 4), p_task=np.round(p, 3).tolist(), in_grid=inside,
                               tsdf=(round(float(vals[tuple(idx)]), 3), round(float(w[tuple(idx)]), 2)) if inside else None)
                    if first is None: first = rec
                    if c.dist < deepest[0]: deepest = (c.dist, rec)
        self.out = dict(first=first, deepest=deepest[1], path_rad=round(float(np.abs(q1 - q0).max()), 3))

header, records = read_run("path_contacts", Path(sys.argv[1]))
trials = [int(t) for t in sys.argv[2].split(",")]
torch.set_num_threads(1); warm_up()
config = PolicyConfig.from_dict(header["config"])
vgn = VGN(header["checkpoint"], device="cpu")
for r in records:
    if r.get("trial") in trials:
        probe = Probe()
        run_posed_trial(header["protocol"], header["scene"], header["objects"], r["seed"], header["policy"], config, vgn, AcceptanceCounter(), probe)
        print(r["trial"], json.dumps(getattr(probe, "out", None)), flush=True)
