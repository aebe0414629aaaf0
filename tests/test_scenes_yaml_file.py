import numpy as np
import pytest

from nbv_mj.errors import InputError
from nbv_mj.sim.scenes.yaml_file import load_scene_yaml, rpy_to_quat

GOOD = """
object_set: test
target: a
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: a, model: m0, position: [0.5, 0.0, 0.05], rpy: [0, 0, 1.0], scale: 0.9}
  - {name: b, model: m1, position: [0.45, 0.05, 0.05]}
"""


def _write(tmp_path, text):
    p = tmp_path / "scene.yaml"
    p.write_text(text)
    return p


def test_valid_scene_parses_and_randomizes_reproducibly(tmp_path):
    p = _write(tmp_path, GOOD)
    s0, s0b, s1 = load_scene_yaml(p, seed=0), load_scene_yaml(p, seed=0), load_scene_yaml(p, seed=1)
    assert s0 == s0b and s0.objects != s1.objects
    assert s0.target == "a" and [o.name for o in s0.objects] == ["a", "b"]
    assert abs(s0.objects[0].position[0] - 0.5) <= 0.01 and s0.objects[0].scale == 0.9


def test_a_group_is_randomized_as_one_rigid_body(tmp_path):
    p = _write(tmp_path, """
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: a, model: m0, position: [0.5, 0.0, 0.05], group: g}
  - {name: b, model: m1, position: [0.5, 0.04, 0.0], group: g}
  - {name: c, model: m1, position: [0.4, 0.1, 0.0]}
""")
    for seed in range(5):
        a, b, _ = load_scene_yaml(p, seed).objects
        offset = np.subtract(b.position, a.position)
        assert np.isclose(np.linalg.norm(offset), np.hypot(0.04, 0.05))  # distance kept
        assert np.allclose(a.quaternion, b.quaternion)  # one common yaw
        yaw = 2 * np.arctan2(a.quaternion[3], a.quaternion[0])
        assert np.allclose(offset[:2], [-0.04 * np.sin(yaw), 0.04 * np.cos(yaw)])  # turned about a
        assert abs(yaw) <= 0.1 and abs(a.position[0] - 0.5) <= 0.01
    # Grouping does not change the draws of the other objects.
    plain = tmp_path / "plain.yaml"
    plain.write_text(p.read_text().replace(", group: g", ""))
    assert load_scene_yaml(plain, 2).objects[2] == load_scene_yaml(p, 2).objects[2]


def test_rpy_quaternion_is_unit_and_matches_yaw():
    q = rpy_to_quat(np.array([0.0, 0.0, np.pi / 2]))
    assert np.allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])


@pytest.mark.parametrize("text, match", [
    ("objects: []", "non-empty"),
    ("foo: 1\nobjects: [{name: a, model: m, position: [0.5, 0, 0]}]", "unknown key"),
    ("objects: [{name: a, position: [0.5, 0, 0]}]", "missing key"),
    ("objects: [{name: a, model: m, position: [0.5, 0]}]", "list of 3 numbers"),
    ("objects: [{name: a, model: m, position: [0.5, 0, 'x']}]", "list of 3 numbers"),
    ("objects: [{name: a, model: m, position: [1.5, 0, 0]}]", "outside the workspace"),
    ("objects: [{name: a, model: m, position: [0.5, 0, 0], scale: -1}]", "scale"),
    ("objects: [{name: a, model: m, position: [0.5, 0, 0], colour: red}]", "unknown key"),
    ("target: z\nobjects: [{name: a, model: m, position: [0.5, 0, 0]}]", "target"),
    ("arm_q: [0, 0, 0, 0, 0, 0, 0]\nobjects: [{name: a, model: m, position: [0.5, 0, 0]}]",
     "joint limits"),
    (("objects: [{name: a, model: m, position: [0.5, 0, 0]},"
      " {name: a, model: m, position: [0.5, 0, 0]}]"), "duplicate"),
    ("objects: [oops", "not valid YAML"),
    ("objects: [{name: a, model: m, position: [0.5, 0, 0], group: 3}]", "group must be a string"),
    ("randomize: {position: 0.01, roll: 1}\nobjects: [{name: a, model: m, position: [0.5, 0, 0]}]",
     "unknown key"),
    ("randomize: {position: x}\nobjects: [{name: a, model: m, position: [0.5, 0, 0]}]", "number"),
    ("- 1\n- 2", "mapping"),
])
def test_invalid_scene_files_name_the_problem(tmp_path, text, match):
    with pytest.raises(InputError, match=match):
        load_scene_yaml(_write(tmp_path, text))


def test_missing_scene_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_scene_yaml(tmp_path / "nope.yaml")
