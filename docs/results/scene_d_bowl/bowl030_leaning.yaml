# Session 28's trial of a bowl for scene (d): bowl030_level.yaml's bowl with its foot against a
# standing sugar box instead; it settles leaning back, its opening 34 deg up. Not adopted.
object_set: vgn:pile/train
target: bowl
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: bowl, model: bowl_poisson_030, scale: 1.75, position: [0.52, 0.02, 0.066], rpy: [-1.5707963, 0, 0], group: propped}
  - {name: prop, model: sugar_box, position: [0.52, -0.060, 0.069], rpy: [0, 0, 1.5707963], group: propped}
  - {name: soup, model: tomato_soup_can, position: [0.42, 0.11, 0.052]}
  - {name: meat, model: potted_meat_can, position: [0.61, 0.10, 0.045], rpy: [0, 0, 0.5]}
