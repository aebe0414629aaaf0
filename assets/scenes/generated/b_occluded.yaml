# Paper hardware scene (b): a low box behind a tall box (as seen from the robot); from the home
# view only part of it shows past the occluder, so the policy has to look around it. The
# neighbours beside it are low (a cup, a blob, a short can), so the hand's palm clears them
# when the fingers close across the box; tall objects there make the target ungraspable
# (scripts/target_graspability.py). The target and the tall box form one group, so every
# randomized trial keeps the target behind it.
object_set: test
target: target_box
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target_box, model: test_16_box, position: [0.56, 0.0, 0.002], rpy: [0, 0, 0.3], group: front}
  - {name: tall_box, model: test_00_box, position: [0.49, 0.0, 0.002], group: front}
  - {name: cup, model: test_04_cup, position: [0.56, 0.105, 0.002]}
  - {name: blob, model: test_07_blob, position: [0.56, -0.10, 0.002], rpy: [0, 0, 0.6]}
  - {name: can, model: test_03_can, position: [0.63, -0.06, 0.002]}
