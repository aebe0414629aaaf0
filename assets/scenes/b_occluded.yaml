# Paper hardware scene (b): a low box in a ring of taller objects; from the home view only
# part of it shows over and between them, so the policy has to look around the occluders.
# The target and the tall box in front of it form one group, so every randomized trial keeps
# the target behind it.
object_set: test
target: target_box
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target_box, model: test_16_box, position: [0.55, 0.0, 0.002], rpy: [0, 0, 0.3], group: front}
  - {name: tall_box, model: test_00_box, position: [0.485, 0.0, 0.002], group: front}
  - {name: cylinder, model: test_01_cylinder, position: [0.55, 0.095, 0.002]}
  - {name: bottle, model: test_18_bottle, position: [0.55, -0.095, 0.002]}
  - {name: can, model: test_19_can, position: [0.635, 0.0, 0.002]}
