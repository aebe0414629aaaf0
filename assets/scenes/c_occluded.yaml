# Paper hardware scene (c): a short box (the candy box at scale 0.8, 10 cm) right behind the wide
# 17 cm popcorn box (as seen from the robot), with low boxes beside it and a can behind; the home
# view sees about 60 % of it, the rest is hidden until the camera moves around the box. It can
# be taken from the top. Target and occluder form one group, so every randomized trial keeps the
# target behind it. The can stands 2.5 cm inside the workspace's far edge (at 1 cm its randomized
# poses could leave it), the vanilla box 1 cm from where it was, clear of the can. VGN's
# packed/test objects; generated-object version: generated/c_occluded.yaml.
object_set: vgn:packed/test
target: target
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: target, model: KoalaCandy_800_tex, scale: 0.8, position: [0.524, 0.02, 0.053], group: behind}
  - {name: wide_box, model: pop_secret_butter, position: [0.45, 0.02, 0.087], group: behind}
  - {name: vanilla, model: BakingVanilla_800_tex, scale: 0.8, position: [0.545, -0.095, 0.040]}
  - {name: cake, model: SoftCakeOrange_800_tex, scale: 0.8, position: [0.56, 0.125, 0.043], rpy: [0, 0, 0.3]}
  - {name: can, model: master_chef_can, scale: 0.8, position: [0.625, -0.06, 0.058]}
