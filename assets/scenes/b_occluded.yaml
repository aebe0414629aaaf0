# Paper hardware scene (b): a low box (the 9.6 cm vanilla box) behind the 24 cm cracker box (as
# seen from the robot); about a third of it shows past the occluder from the home view, and it
# can be taken from the top. The neighbours beside it are low (packed/test boxes at scale 0.8,
# 7-9 cm), so the hand's palm clears them when the fingers close across the target. The target
# and the tall box form one group, so every randomized trial keeps the target behind it.
# VGN's packed/test objects; generated-object version: generated/b_occluded.yaml.
object_set: vgn:packed/test
target: target
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target, model: BakingVanilla_800_tex, position: [0.56, 0.0, 0.049], group: front}
  - {name: tall_box, model: cracker_box, position: [0.47, 0.0, 0.12], group: front}
  - {name: cake, model: SoftCakeOrange_800_tex, scale: 0.8, position: [0.56, 0.11, 0.043]}
  - {name: dumplings, model: PotatoeDumplings_800_tex, scale: 0.8, position: [0.56, -0.10, 0.037], rpy: [0, 0, 0.6]}
  - {name: tea, model: FruitTea_800_tex, scale: 0.8, position: [0.64, -0.04, 0.047]}
