# Session 28's trial of a bowl for scene (d): pile/train's bowl_poisson_028 (0.30 kg) at scale 2.8
# (20.7 cm across, 8.4 cm deep, its rim wall about 1.2 cm thick at that scale),
# on its side on a flat box (box_poisson_002), its opening 8 deg up. Not adopted.
object_set: vgn:pile/train
target: bowl
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: bowl, model: bowl_poisson_028, scale: 2.8, position: [0.50, 0.03, 0.112], rpy: [-1.5707963, 0, 0], group: propped}
  - {name: prop, model: box_poisson_002, position: [0.50, -0.045, 0.029], group: propped}
  - {name: soup, model: tomato_soup_can, position: [0.40, -0.10, 0.052]}
  - {name: meat, model: potted_meat_can, position: [0.62, 0.12, 0.045], rpy: [0, 0, 0.3]}
