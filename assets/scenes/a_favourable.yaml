# Paper hardware scene (a): the target stands in the open, well visible from the home view.
# VGN's packed/test objects (the paper's Table II set, read from the shared folder by name,
# docs/protocol.md); generated-object version: generated/a_favourable.yaml. Positions are the
# object origins (VGN meshes: the box centre, so z = half the height + 2 mm) in the robot base
# frame, m; rpy in rad. The target, a 6.5 x 6.8 x 13.8 cm tea box, fits the 8 cm hand; its
# neighbours (at scale 0.8) are lower and at least 6 cm away, so the hand has room around it.
object_set: vgn:packed/test
target: target
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target, model: FennelTea_800_tex, position: [0.50, 0.00, 0.071]}
  - {name: pudding, model: pudding_box, scale: 0.8, position: [0.40, 0.10, 0.047]}
  - {name: can, model: master_chef_can, scale: 0.8, position: [0.62, -0.10, 0.058]}
  - {name: candy, model: KoalaCandy_800_tex, scale: 0.8, position: [0.61, 0.10, 0.053], rpy: [0, 0, 1.0]}
