# Paper hardware scene (c): a short can right behind a wide, tall box (as seen from the robot)
# with a bottle and a mug beside it; the home view sees only part of it, the rest is hidden
# until the camera moves around the box. Can and box form one group, so every randomized
# trial keeps the can behind the box.
object_set: test
target: target_can
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target_can, model: test_03_can, position: [0.515, 0.03, 0.002], group: behind}
  - {name: wide_box, model: test_08_box, position: [0.45, 0.03, 0.002], group: behind}
  - {name: bottle, model: test_10_bottle, position: [0.525, -0.06, 0.002]}
  - {name: mug, model: test_13_mug, position: [0.54, 0.125, 0.002], rpy: [0, 0, 2.0]}
  - {name: cup, model: test_12_cup, position: [0.62, -0.07, 0.002]}
