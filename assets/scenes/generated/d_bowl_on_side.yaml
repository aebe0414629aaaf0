# Paper hardware scene (d): a bowl lying on its side, which top-down grasps cannot take. The
# bowl is the test set's test_06_bowl at scale 2 (12.2 cm across, 8.8 cm deep, 0.46 kg): deeper
# than the hand opens (8 cm), so no top-down grasp spans it across its axis, and its top is a
# horizontal wall that fingers from above cannot pinch. Only tilted grasps at the rim lift it
# (the free hand: 46-85 deg from straight down; docs/results/README.md, "Fixed scenes"). Its
# axis is horizontal, opening towards +y (sideways to the robot): its rounded back cannot rest
# like that alone, so its foot leans on a tall box; the two form one group and are randomized
# together. The bowl's origin (the centre of its foot) sits one rim radius above the table.
object_set: test
target: bowl
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: bowl, model: test_06_bowl, scale: 2.0, position: [0.52, -0.04, 0.064], rpy: [-1.5707963, 0, 0], group: propped}
  - {name: prop, model: test_08_box, position: [0.52, -0.0945, 0.002], group: propped}
  - {name: cylinder, model: test_09_cylinder, position: [0.42, 0.10, 0.002]}
  - {name: bottle, model: test_10_bottle, position: [0.64, -0.12, 0.002]}
  - {name: blob, model: test_15_blob, position: [0.63, 0.13, 0.002], rpy: [0, 0, 0.5]}
