"""Why a detector's clutter-removal grasps fail: the outcome of each attempt and, for the open
hand's collisions on the way in, which part of the hand touched what.

Replays `nbv-mj clutter` rounds (the same scenes, grasps and trials; the outcomes are checked
against the rounds file of that run) with a grasp world that, after a collision, looks at the
first pose of the approach where the open hand touches something: at the pre-grasp or how far
into the approach, the hand's geoms in contact, the other side (table or object) and the contact
points in the hand frame. A diagnostic: nothing in the world changes.

  .venv/bin/python scripts/clutter_failures.py --checkpoint CKPT --rounds-file F.rounds.jsonl \
      --out F.failures.json
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import mujoco
import numpy as np

from nbv_mj.geometry import invert
from nbv_mj.grasping.detection import VGN
from nbv_mj.physics import PhysicsConfig
from nbv_mj.sim.object_sets import load_object_set
from nbv_mj.sim.world import TABLE_BODY
from nbv_mj.training import clutter, grasp_trial
from nbv_mj.training.clutter import ClutterConfig
from nbv_mj.training.grasp_trial import GraspWorld, Outcome


class DiagnosedWorld(GraspWorld):
    """A grasp world that describes its collisions (into the class-level ``records``)."""

    records: list[dict] = []

    def trial(self, T_world_tcp):
        result = super().trial(T_world_tcp)
        record = {"outcome": result.outcome.name.lower(), "approach_z": float(np.asarray(T_world_tcp)[2, 2])}
        if result.outcome == Outcome.COLLISION:
            record.update(self._first_contact(np.asarray(T_world_tcp, dtype=np.float64)))
        DiagnosedWorld.records.append(record)
        return result

    def _first_contact(self, T_world_tcp: np.ndarray) -> dict:
        m, d, cfg = self.model, self.data, self.config
        mujoco.mj_setState(m, d, self._snapshot, grasp_trial._STATE)
        self._kinematic_filter(True)
        try:
            d.qpos[self._finger_qpos] = grasp_trial.panda.MAX_WIDTH / 2.0
            n = int(np.ceil(cfg.pregrasp_offset / cfg.approach_step)) + 1
            T = T_world_tcp.copy()
            for back in np.linspace(cfg.pregrasp_offset, 0.0, n):
                T[:3, 3] = T_world_tcp[:3, 3] - back * T_world_tcp[:3, 2]
                T_hand = T @ grasp_trial._T_TCP_HAND
                if self._open_hand_collides_at(T_hand):
                    return {"depth_into_approach": float(cfg.pregrasp_offset - back),
                            "contacts": self._describe(invert(T_hand))}
        finally:
            self._kinematic_filter(False)
        return {"depth_into_approach": None, "contacts": []}

    def _describe(self, T_hand_world: np.ndarray) -> list[dict]:
        m, d = self.model, self.data
        table = m.body(TABLE_BODY).id
        out = []
        for c in d.contact[:d.ncon]:
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            hand, other = (g1, g2) if self._is_hand[g1] else (g2, g1)
            part = m.geom(hand).name or f"geom{hand}"
            for side in ("left_", "right_"):
                part = part.removeprefix(side)
            p = T_hand_world[:3, :3] @ c.pos + T_hand_world[:3, 3]
            out.append({"hand": part, "other": "table" if m.geom_bodyid[other] == table else "object",
                        "hand_frame": [round(float(v), 4) for v in p]})
        return out


def summarise(records: list[dict]) -> dict:
    """Outcome counts and, over collisions, the parts and sides of the first contact."""
    collisions = [r for r in records if r["outcome"] == "collision"]
    parts = Counter("+".join(sorted({c["hand"] for c in r["contacts"]})) for r in collisions)
    others = Counter("+".join(sorted({c["other"] for c in r["contacts"]})) for r in collisions)
    at_pregrasp = sum(r["depth_into_approach"] == 0.0 for r in collisions)
    # The authors' palm is 63 mm deep only at the flange; from z = 2 cm down it spans
    # |x| <= 2 cm (their hand.obj), ours |x| <= 3.15 cm over its whole height.
    beyond = sum(all(c["hand"] in ("hand_palm", "camera_housing", "camera_bracket")
                     and (c["hand"] != "hand_palm" or (abs(c["hand_frame"][0]) > 0.02 and c["hand_frame"][2] > 0.02))
                     for c in r["contacts"]) for r in collisions)
    return {"attempts": len(records), "outcomes": dict(Counter(r["outcome"] for r in records)),
            "upward_approach": sum(r["approach_z"] > 0 for r in records),
            "collisions": {"total": len(collisions), "at_pregrasp": at_pregrasp,
                           "hand_parts": dict(parts.most_common()), "touching": dict(others.most_common()),
                           "only_outside_authors_hand_envelope": beyond}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None, help="VGN checkpoint (default: the shipped weights)")
    parser.add_argument("--rounds-file", type=Path, required=True, help="the clutter run's .rounds.jsonl")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rows = [json.loads(line) for line in args.rounds_file.read_text().splitlines() if line.strip()]
    stored = dict(rows[0]["config"])
    physics = PhysicsConfig(**stored.pop("physics"))
    config = ClutterConfig(**stored, physics=physics)
    models = load_object_set(config.objects)
    vgn = VGN(config.checkpoint if args.checkpoint is None else args.checkpoint)
    worker = clutter.ClutterWorker(config, models, vgn)
    clutter.GraspWorld = DiagnosedWorld  # the rounds build their worlds through this name
    per_round = []
    for row in sorted(rows, key=lambda r: r["round"]):
        DiagnosedWorld.records = []
        _, replay = clutter.clutter_round(worker, row["round"])
        outcomes = [r["outcome"] for r in DiagnosedWorld.records]
        if replay is None or outcomes != row["outcomes"]:
            raise SystemExit(f"round {row['round']} replays as {outcomes}, not {row['outcomes']}: "
                             "another code version or checkpoint")
        per_round.append({"round": row["round"], "attempts": DiagnosedWorld.records})
    records = [a for r in per_round for a in r["attempts"]]
    result = {"checkpoint": config.checkpoint, "rounds_file": str(args.rounds_file), **summarise(records),
              "rounds": per_round}
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "rounds"}, indent=1))


if __name__ == "__main__":
    main()
