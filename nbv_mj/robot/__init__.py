"""The robot seam: the interface that the simulator and the hardware driver both implement, the
Panda's description (limits, frames, MJCF builders), IK, differential IK, trajectory timing and
grasp execution. Nothing here imports the simulator or the hardware drivers.

The public names resolve on first use, so that ``import nbv_mj.robot`` loads neither MuJoCo nor
mink.
"""

from __future__ import annotations

from nbv_mj.lazy import lazy_exports

__all__, __getattr__ = lazy_exports(__name__, {
    "ArmPositionLimit": "diff_ik",
    "DiffIKConfig": "diff_ik",
    "DifferentialIK": "diff_ik",
    "twist_of_site": "diff_ik",
    "GraspExecutionConfig": "grasp_execution",
    "GraspMotionError": "grasp_execution",
    "GraspPlan": "grasp_execution",
    "GraspVerdict": "grasp_execution",
    "approach_poses": "grasp_execution",
    "execute_grasp": "grasp_execution",
    "grasp_plan_failure": "grasp_execution",
    "judge_grasp": "grasp_execution",
    "plan_grasp": "grasp_execution",
    "IKConfig": "ik",
    "IKResult": "ik",
    "PoseIK": "ik",
    "DepthFrame": "interface",
    "JointState": "interface",
    "Robot": "interface",
    "time_joint_path": "trajectory",
})
