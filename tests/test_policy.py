"""The next-best-view policy's candidate views and their information gain (the untrained network
only fills the policy's detector slot), and its update under both stop rules (the paper's order
and the authors' code's, ``stopping="reference"``) on a scripted detector."""

import numpy as np

from nbv_mj.geometry import Intrinsics, invert
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.policies.policy import NextBestViewPolicy
from nbv_mj.policies.selection import PlannedGrasp
from nbv_mj.robot import panda
from nbv_mj.robot.interface import DepthFrame


def test_nbv_keeps_only_reachable_views_rolling_those_it_must(untrained_vgn):
    ik = robot_only_ik()
    policy = NextBestViewPolicy(PolicyConfig(), untrained_vgn, ik)
    T_tcp_cam = invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM
    policy.activate(np.array([0.46, -0.04, 0.0]), np.array([0.54, 0.04, 0.12]), T_tcp_cam, panda.HOME)
    assert len(policy.candidates) == 16  # two of them only with the image rolled about the axis
    for T in policy.candidates:
        assert ik.solve(T @ invert(T_tcp_cam), panda.HOME).reachable
        assert np.isclose(np.linalg.norm(T[:3, 3] - policy.sphere.centre), policy.sphere.radius)
        to_centre = (policy.sphere.centre - T[:3, 3]) / policy.sphere.radius
        assert np.allclose(T[:3, 2], to_centre)  # still looking at the box centre
    far = NextBestViewPolicy(PolicyConfig(), untrained_vgn, ik)
    far.activate(np.array([1.5, -0.04, 0.0]), np.array([1.6, 0.04, 0.12]), T_tcp_cam, panda.HOME)
    assert len(far.candidates) == 0  # out of reach: the episode aborts with "no reachable view"


def test_nbv_gain_counts_the_hidden_voxels_of_the_box(untrained_vgn):
    """With every voxel observed behind a surface, each view reveals part of the box, never more."""
    ik = robot_only_ik()
    T_tcp_cam = invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM
    policy = NextBestViewPolicy(PolicyConfig(), untrained_vgn, ik)
    policy.activate(np.array([0.46, -0.04, 0.0]), np.array([0.54, 0.04, 0.12]), T_tcp_cam, panda.HOME)
    tsdf = policy.map.tsdf
    tsdf.values_wp.numpy()[:] = -0.5  # every voxel observed behind a surface, none in front
    tsdf.weights_wp.numpy()[:] = 1.0
    policy.frame_intrinsics = Intrinsics()
    gains = policy._gains(policy.candidates)
    box_voxels = np.prod(np.round((np.array([0.08, 0.08, 0.12])) / policy.config.voxel_size))
    assert gains.min() > 0 and gains.max() <= box_voxels


# The update's stop rules, on a scripted detector: each update's detection answers the next
# scripted quality grid, and the best target grasp is the voxel the script names; the frames are
# fused for real, and the gain of every view is the scripted one.

VOXEL = (20, 20, 10)
BOX = (np.array([0.46, -0.04, 0.0]), np.array([0.54, 0.04, 0.12]))


class ScriptedVGN:
    """Answers detection ``n`` with the quality ``qualities[n]`` at :data:`VOXEL` (0 elsewhere),
    inside the surface mask unless ``outside[n]``, and one grasp there."""

    def __init__(self, qualities: list[float], outside: frozenset[int] = frozenset()) -> None:
        self.qualities, self.outside, self.calls = qualities, outside, 0

    def start_detection(self, values, weights, T_base_task, voxel_size, config):
        from types import SimpleNamespace

        from nbv_mj.grasping.detection import QualityGrid

        import torch

        n, self.calls = self.calls, self.calls + 1
        smoothed = torch.zeros((40, 40, 40))
        smoothed[VOXEL] = self.qualities[min(n, len(self.qualities) - 1)]
        surface = torch.ones((40, 40, 40), dtype=torch.bool)
        surface[VOXEL] = n not in self.outside
        grasp = PlannedGrasp(np.eye(4), np.eye(4), 0.05, float(smoothed[VOXEL]), VOXEL, plan=None)
        detection = SimpleNamespace(grasps=[grasp], quality=QualityGrid(smoothed, surface))
        return SimpleNamespace(result=lambda: detection)  # a PendingDetection's interface


def _scripted_policy(config: PolicyConfig, vgn: ScriptedVGN, gain: float = 100.0) -> NextBestViewPolicy:
    policy = NextBestViewPolicy(config, vgn, robot_only_ik())
    policy.activate(*BOX, invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM, panda.HOME)
    policy.selector.select = lambda grasps, q: grasps[0] if grasps else None  # every grasp executable
    policy.selector.entered = lambda grasp, q: grasp  # straight to its pre-grasp
    policy._gains = lambda candidates: np.full(len(candidates), gain)
    return policy


def _run(policy: NextBestViewPolicy, max_updates: int = 100) -> tuple[list, object]:
    """Update on one fixed frame until the policy stops; the move decisions and the last one."""
    T = policy.candidates[0]
    depth = np.full((480, 640), float(np.linalg.norm(T[:3, 3] - policy.sphere.centre)), np.float32)
    moves = []
    for stamp in range(max_updates):
        decision = policy.update(DepthFrame(depth, Intrinsics(), T, float(stamp)), panda.HOME)
        if decision.action != "move":
            return moves, decision
        moves.append(decision)
    raise AssertionError("the policy never stopped")


def test_reference_stops_on_a_stable_grasp_before_fusing_the_next_frame():
    """Paper order: the update whose detection makes the T-window stable stops; reference order:
    the next update stops on the previous update's best grasp, without fusing its frame."""
    paper = _scripted_policy(PolicyConfig(window=3), ScriptedVGN([0.95]))
    moves, last = _run(paper)
    assert (len(moves), last.action, last.reason) == (2, "grasp", "stable grasp")
    assert (paper.views, paper.updates) == (3, 3) and last.trace is not None
    reference = _scripted_policy(PolicyConfig(window=3, stopping="reference"), ScriptedVGN([0.95]))
    moves, last = _run(reference)
    assert (len(moves), last.action, last.reason) == (3, "grasp", "stable grasp")
    assert (reference.views, reference.updates) == (3, 4)
    assert last.trace is None and last.grasp is moves[-1].grasp  # the previous update's grasp
    assert all(m.trace is not None and m.trace.view_gains is not None for m in moves)


def test_reference_averages_the_masked_quality_and_wants_it_nonzero_in_all_T_updates():
    """One update with the voxel outside the surface mask: the paper's smoothed average does not
    see it; the reference's masked one does, and its all-non-zero rule waits until that update
    has left the window, though 11 of 12 at 0.99 average above epsilon."""
    paper = _scripted_policy(PolicyConfig(), ScriptedVGN([0.99], outside=frozenset({0})))
    _, last = _run(paper)
    assert (paper.views, last.reason) == (12, "stable grasp")
    reference = _scripted_policy(PolicyConfig(stopping="reference"), ScriptedVGN([0.99], outside=frozenset({0})))
    _, last = _run(reference)
    assert (reference.views, reference.updates, last.reason) == (13, 14, "stable grasp")
    # the mean alone would not wait: 11 of 12 at 0.99 is 0.9075 > 0.9
    assert 11 * 0.99 / 12 > PolicyConfig().quality_threshold


def test_reference_counts_the_budget_in_views_before_fusing():
    paper = _scripted_policy(PolicyConfig(max_updates=5, window=3), ScriptedVGN([0.5]))
    _, last = _run(paper)
    assert (paper.views, paper.updates, last.reason) == (5, 5, "T_max updates")
    reference = _scripted_policy(PolicyConfig(max_updates=5, window=3, stopping="reference"), ScriptedVGN([0.5]))
    _, last = _run(reference)
    assert (reference.views, reference.updates, last.reason) == (5, 6, "T_max views")
    assert last.action == "grasp" and last.trace is None


def test_reference_tests_the_gain_once_more_than_T_views_were_taken():
    paper = _scripted_policy(PolicyConfig(window=3), ScriptedVGN([0.5]), gain=4.0)
    _, last = _run(paper)
    assert (paper.views, last.reason) == (3, "gain 4 < G_min")
    reference = _scripted_policy(PolicyConfig(window=3, stopping="reference"), ScriptedVGN([0.5]), gain=4.0)
    _, last = _run(reference)
    assert (reference.views, reference.updates, last.reason) == (4, 4, "gain 4 < G_min")
    assert last.trace is not None and last.trace.chosen_view == 0


def test_no_grasp_on_the_target_aborts_with_the_rule_that_fired():
    vgn = ScriptedVGN([0.5])
    policy = _scripted_policy(PolicyConfig(max_updates=2, stopping="reference"), vgn)
    policy.selector.select = lambda grasps, q: None
    _, last = _run(policy)
    assert (last.action, last.reason, last.grasp) == ("abort", "no grasp on the target (T_max views)", None)


def test_the_controller_flies_each_view_with_the_roll_it_was_scored_and_checked_with(untrained_vgn):
    """The gain is scored, and the IK checked, for each candidate's pose, roll included; flown
    (the controller's twists integrated, no arm) from the camera at activation, the camera
    arrives in that pose. Before, the controller kept the current image up and arrived rolled
    by up to 180 degrees from the pose scored."""
    from scipy.spatial.transform import Rotation

    from nbv_mj.geometry import rotation_angle
    from nbv_mj.planning.controller import camera_twist

    ik = robot_only_ik()
    T_tcp_cam = invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM
    policy = NextBestViewPolicy(PolicyConfig(), untrained_vgn, ik)
    policy.activate(*BOX, T_tcp_cam, panda.HOME)
    start = ik.forward(panda.HOME) @ T_tcp_cam
    unrolled = policy.sphere.candidates(up=-start[:3, 1])
    rolled = [rotation_angle(T[:3, :3], U[:3, :3]) > 1.0 for T, U in zip(policy.candidates, unrolled)]
    assert 0 < sum(rolled) < len(rolled)  # some views are reachable only rolled
    dt = 1.0 / 30.0
    for goal in policy.candidates:
        T = start.copy()
        for _ in range(30 * 20):
            twist = camera_twist(T, goal, policy.sphere)
            T[:3, 3] += twist[:3] * dt
            T[:3, :3] = Rotation.from_rotvec(twist[3:] * dt).as_matrix() @ T[:3, :3]
        assert np.linalg.norm(T[:3, 3] - goal[:3, 3]) < 1e-3
        assert np.degrees(rotation_angle(T[:3, :3], goal[:3, :3])) < 1.0


def test_the_trace_holds_the_best_target_grasp_of_its_own_pass_under_the_runs_rule():
    """The same grasp as a second VGN pass with the threshold at 0 and no NMS, the first that
    the run's on-target rule takes (the pictures' old extra pass always used the fingertips)."""
    import torch

    from nbv_mj.grasping.detection import VGN, DetectionConfig
    from nbv_mj.grasping.network import VGNNet
    from nbv_mj.policies.config import SelectionConfig

    torch.manual_seed(0)
    net = VGNNet()
    with torch.no_grad():  # widths the filter keeps
        net.heads["width"].bias.fill_(3.0)
    vgn = VGN.from_network(net)
    found = []
    for rule in ("tcp", "fingertips"):
        policy = NextBestViewPolicy(PolicyConfig(selection=SelectionConfig(grasp_on_target=rule)), vgn, robot_only_ik())
        policy.activate(*BOX, invert(panda.T_HAND_TCP) @ panda.T_HAND_CAM, panda.HOME)
        T = policy.candidates[0]
        depth = np.full((480, 640), float(np.linalg.norm(T[:3, 3] - policy.sphere.centre)), np.float32)
        trace = policy.update(DepthFrame(depth, Intrinsics(), T, 0.0), panda.HOME).trace
        m = policy.map
        again = vgn.detect(m.tsdf.values, m.tsdf.weights, m.T_base_task, policy.config.voxel_size,
                           DetectionConfig(threshold=0.0, nms_window=1, sigma=policy.detection.sigma))
        expected = next(g for g in again if policy.selector.on_target(g))
        assert trace.best_target.voxel == expected.voxel and trace.best_target.quality == expected.quality
        if rule == "tcp":  # the TCP's voxel lies in the box
            assert trace.target_quality >= expected.quality
        found.append(trace.best_target.voxel)
    assert found[0] != found[1]  # the rule decides
