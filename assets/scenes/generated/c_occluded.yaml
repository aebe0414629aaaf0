# Paper hardware scene (c): a short can right behind a wide, tall box (as seen from the robot),
# with a bowl and a blob beside it and a cup behind; the home view sees only part of the can,
# the rest is hidden until the camera moves around the box. Can and box form one group, so
# every randomized trial keeps the can behind the box; the low objects beside it leave the hand
# room to close across the can.
object_set: test
target: target_can
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target_can, model: test_03_can, position: [0.525, 0.02, 0.002], group: behind}
  - {name: wide_box, model: test_08_box, position: [0.45, 0.02, 0.002], group: behind}
  - {name: bowl, model: test_14_bowl, position: [0.55, -0.085, 0.002]}
  - {name: blob, model: test_15_blob, position: [0.56, 0.125, 0.002], rpy: [0, 0, 2.0]}
  - {name: cup, model: test_12_cup, position: [0.64, -0.08, 0.002]}
