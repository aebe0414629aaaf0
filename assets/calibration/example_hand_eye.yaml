# Example hand-eye calibration for nbv_mj's hardware driver (docs/hardware.md).
#
# EXAMPLE ONLY: a plausible RealSense mount on a Franka Hand, not a measurement. The driver
# refuses a file marked `example: true` unless told otherwise (tests, dry runs), because a
# wrong extrinsic puts every depth point in the wrong place. Calibrate your own mount and
# write the result in this format (nbv_mj.hardware.calibration.save_hand_eye does).
#
# T_flange_cam is the pose of the depth camera's OPTICAL frame (z forward, x right, y down)
# in the Franka FLANGE frame (libfranka's F frame, at the end of link 7 / panda_link8):
#     p_flange = T_flange_cam @ p_cam
version: 1
T_flange_cam:
  # Camera 7 cm off the flange axis along the hand's x axis, 4.5 cm down the flange z axis,
  # looking along the approach direction; the Franka Hand is turned -45 deg about flange z.
  translation: [0.0495, -0.0495, 0.045]              # metres
  quaternion_xyzw: [0.0, 0.0, -0.38268343, 0.92387953]  # rotation -45 deg about z
  # Alternatively a full matrix instead of translation + quaternion_xyzw:
  # matrix: [[0.70710678, 0.70710678, 0.0, 0.0495],
  #          [-0.70710678, 0.70710678, 0.0, -0.0495],
  #          [0.0, 0.0, 1.0, 0.045],
  #          [0.0, 0.0, 0.0, 1.0]]
camera_serial: null        # set to your camera's serial to refuse any other camera
method: "example values, not calibrated"
example: true
