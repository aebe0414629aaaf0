# Paper hardware scene (d): a bowl lying on its side (rolled by pi/2 about x, opening towards
# -y), which top-down grasps cannot take. A bowl's rounded back cannot rest on its side alone,
# so its foot leans on a small box; the two form one group and are randomized together.
# The bowl's origin (the centre of its foot) sits one rim radius above the table.
object_set: test
target: bowl
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: bowl, model: test_06_bowl, position: [0.52, 0.0, 0.033], rpy: [1.5707963, 0, 0], group: propped}
  - {name: prop, model: test_16_box, position: [0.52, 0.032, 0.002], group: propped}
  - {name: cylinder, model: test_09_cylinder, position: [0.43, -0.08, 0.002]}
  - {name: bottle, model: test_10_bottle, position: [0.61, 0.1, 0.002]}
  - {name: blob, model: test_15_blob, position: [0.61, -0.08, 0.002], rpy: [0, 0, 0.5]}
