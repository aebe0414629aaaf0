"""The view candidates on the hemisphere over the target box (paper Sec. III-B.2)."""

import numpy as np

from nbv_mj.planning.views import ViewSphere


def test_view_sphere_radius_and_candidates():
    s = ViewSphere.around([0.45, -0.05, 0.0], [0.55, 0.05, 0.1])
    assert np.isclose(s.radius, 0.5 * 0.1 + 0.3)
    views = s.candidates()
    assert views.shape == (16, 4, 4)
    for T in views:
        assert np.isclose(np.linalg.norm(T[:3, 3] - s.centre), s.radius)
        to_centre = (s.centre - T[:3, 3]) / s.radius
        assert np.allclose(T[:3, 2], to_centre)  # optical axis at the box centre
    polar = np.degrees(np.arccos((views[:, 2, 3] - s.centre[2]) / s.radius))
    assert np.allclose(sorted(set(np.round(polar, 6))), [15.0, 30.0])
    assert np.allclose(s.top()[:3, 3], s.centre + [0.0, 0.0, s.radius])  # the baselines' pole
