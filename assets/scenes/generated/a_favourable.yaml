# Paper hardware scene (a): the target stands in the open, well visible from the home view.
# Objects from the project's generated test split (assets/objects/test); positions are the
# object origins (base centre) in the robot base frame, m; rpy in rad.
object_set: test
target: target_can
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target_can, model: test_11_can, position: [0.50, 0.00, 0.002]}
  - {name: bottle, model: test_02_bottle, position: [0.42, 0.09, 0.002]}
  - {name: box, model: test_16_box, position: [0.60, -0.08, 0.002], rpy: [0, 0, 0.4]}
  - {name: blob, model: test_07_blob, position: [0.59, 0.08, 0.002], rpy: [0, 0, 1.0]}
