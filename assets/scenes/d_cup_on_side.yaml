# Paper hardware scene (d): a vessel on its side, which top-down grasps cannot take. VGN's
# packed sets hold no bowl, so the vessel is packed/train's mug (the paper's Table II objects
# have no vessel at all; the other objects are packed/train too, one set per file). It lies on
# its side, axis horizontal, opening sideways (+y), handle towards the robot: its body is 8.7 cm
# across and 10.5 cm long, wider and longer than the hand opens (8 cm), so no top-down grasp
# spans it; the free hand lifts it only with grasps tilted about 50-55 deg from straight down,
# 1-2 of 120 datagen-style candidates per randomized trial (scripts/target_graspability.py
# --scene assets/scenes/d_cup_on_side.yaml --trials 4 --candidates 120). rpy turns the mug's
# axis (its z) to +y and its handle (its -y) to -x. The sugar box stands 3 cm inside the
# workspace's far edge (at 1 cm some randomized poses left it). Generated-object bowl version:
# generated/d_bowl_on_side.yaml.
object_set: vgn:packed/train
target: mug
randomize: {position: 0.01, yaw: 0.1}
objects:
  - {name: mug, model: mug, position: [0.52, -0.02, 0.046], rpy: [-1.5707963, -1.5707963, 0]}
  - {name: soup, model: tomato_soup_can, position: [0.42, 0.10, 0.052]}
  - {name: sugar, model: sugar_box, position: [0.62, -0.11, 0.089]}
  - {name: meat, model: potted_meat_can, position: [0.63, 0.12, 0.045], rpy: [0, 0, 0.5]}
