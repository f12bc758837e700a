# The shipped arm: a Franka Panda (pybullet_data's franka_panda/panda.urdf) carrying the camera in its hand,
# beside a turntable under the object (the simulation package's scene; docs/your-arm.md explains every key).
# Lengths in metres, angles in degrees unless the key says _rad.
urdf: pybullet_data://franka_panda/panda.urdf   # a path (relative to this file) or <python package>://<path>
arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
locked_joints: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}   # held still (m or rad)
tool_link: panda_hand
# the camera optical frame (z forward, x right, y down) in the tool link: 12 cm along the hand's z axis,
# turned 270 degrees about it (the simulation package's scene: CAMERA_IN_HAND, CAMERA_ROLL_IN_HAND_DEG)
camera_mount: {xyz: [0.0, 0.0, 0.12], rpy_deg: [0.0, 0.0, 270.0]}
# the arm's base link in the workcell frame (origin on the turntable axis at the table top, z up)
base: {xyz: [-0.60, 0.0, 0.0], yaw_deg: 0.0}
# the turntable: one more revolute joint about the workcell z axis; the arm serves camera azimuths (in the
# workcell frame) inside arm_sector_deg, the turntable turns the object so that a target outside goes to home
turntable: {joint: turntable_joint, arm_sector_deg: [115.0, 155.0], home_azimuth_deg: 135.0}
# hemisphere centre above the turntable axis (the object set's centre height; a driver parameter can override)
centre_height: 0.05
# reachability map: viewpoints the arm reaches everywhere on its sector (measured, docs/simulation.md)
reach: {elevation_deg: [10.0, 80.0], radius: [0.25, 0.45]}
# joint velocity limits used to time trajectories (rad/s; the URDF's, scaled down for a gentle motion)
velocity_scale: 0.5
# what every move is checked against (core.planning_scene): the table top, the object body (the simulation package's object
# sets: the cups 10 cm tall, 4 cm in radius; the figures about 15 cm), the camera housing in the hand
planning_scene: {table_height: 0.0, table_margin: 0.01, object_radius: 0.08, object_height: 0.16, object_margin: 0.03,
                 camera_box: [0.06, 0.06, 0.05]}
# how moves are planned and timed (core.motion; its velocity_scale is the one above): accelerations, RRT-Connect's
# time budget when the straight joint path is blocked, its seed
motion: {acceleration_rad_s2: 2.0, planning_time_s: 1.0, seed: 0}
turntable_velocity_rad_s: 1.0
# settle: every joint within this of its target and still (rad), and IK acceptance
settle_tolerance_rad: 0.01
ik: {position_tol: 0.01, angle_tol_deg: 1.0, damping: 0.05, restarts: 24, seed: 0}
