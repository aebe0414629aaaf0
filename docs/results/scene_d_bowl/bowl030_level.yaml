# Session 28's trial of a bowl for scene (d) (docs/results/README.md, "A bowl for (d)"): pile/train's
# bowl_poisson_030 at scale 1.75 (12.6 cm across, 8.4 cm deep: deeper than the hand opens, the
# generated (d)'s rule; 1.17 kg, its URDF's mass), on its side, opening +y, its back resting on a
# flat box (box_poisson_000, 4.1 cm tall) so that its axis stays within 15 deg of horizontal
# (its opening 8 deg down), the test of tests/test_scenes_make.py. Not adopted: assets/scenes/d_cup_on_side.yaml stays.
object_set: vgn:pile/train
target: bowl
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: bowl, model: bowl_poisson_030, scale: 1.75, position: [0.52, 0.02, 0.078], rpy: [-1.5707963, 0, 0], group: propped}
  - {name: prop, model: box_poisson_000, position: [0.52, -0.052, 0.022], rpy: [0, 0, 1.5707963], group: propped}
  - {name: soup, model: tomato_soup_can, position: [0.42, 0.11, 0.052]}
  - {name: meat, model: potted_meat_can, position: [0.61, 0.11, 0.045], rpy: [0, 0, 0.3]}
