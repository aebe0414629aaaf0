import numpy as np

from nbv_mj.geometry import look_at
from nbv_mj.planning.controller import ControllerConfig, camera_twist, radial_correction, rotation_vector
from nbv_mj.planning.views import ViewSphere


def _sphere():
    return ViewSphere.around([0.45, -0.05, 0.0], [0.55, 0.05, 0.1])


def test_view_sphere_radius_and_candidates():
    s = _sphere()
    assert np.isclose(s.radius, 0.5 * 0.1 + 0.3)
    views = s.candidates()
    assert views.shape == (16, 4, 4)
    for T in views:
        assert np.isclose(np.linalg.norm(T[:3, 3] - s.centre), s.radius)
        to_centre = (s.centre - T[:3, 3]) / s.radius
        assert np.allclose(T[:3, 2], to_centre)  # optical axis at the box centre
    polar = np.degrees(np.arccos((views[:, 2, 3] - s.centre[2]) / s.radius))
    assert np.allclose(sorted(set(np.round(polar, 6))), [15.0, 30.0])


def test_radial_correction_pushes_out_only_inside_the_sphere():
    s = _sphere()
    inside = s.centre + np.array([0.0, 0.0, 0.5 * s.radius])
    v = radial_correction(inside, s, gain=2.0)
    assert v[2] > 0 and np.allclose(v[:2], 0)
    outside = s.centre + np.array([0.0, 0.0, 1.2 * s.radius])
    assert np.allclose(radial_correction(outside, s, 2.0), 0)


def test_twist_is_capped_and_heads_to_goal():
    s = _sphere()
    T = look_at(s.centre + [-s.radius, 0, 0.05], s.centre)
    goal = s.centre + [0, 0, s.radius]
    twist = camera_twist(T, goal, s, ControllerConfig())
    v = twist[:3]
    assert np.linalg.norm(v) <= 0.05 + 1e-9 + np.linalg.norm(radial_correction(T[:3, 3], s, 2.0))
    assert v @ (goal - T[:3, 3]) > 0


def test_orientation_term_turns_the_camera_towards_the_centre():
    s = _sphere()
    eye = s.centre + [0.0, 0.0, s.radius]
    T = look_at(eye, s.centre + [0.1, 0.0, 0.0])  # looking past the centre
    w = camera_twist(T, eye, s)[3:]
    # Rotating by w for a short time must reduce the angle between optical axis and centre.
    R_next = _exp(w * 0.05) @ T[:3, :3]
    to_c = (s.centre - eye) / np.linalg.norm(s.centre - eye)
    assert R_next[:, 2] @ to_c > T[:3, 2] @ to_c


def test_rotation_vector_round_trip():
    rv = np.array([0.3, -0.2, 0.5])
    assert np.allclose(rotation_vector(_exp(rv)), rv)


def _exp(rv):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rv).as_matrix()
