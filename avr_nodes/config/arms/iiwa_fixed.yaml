# A KUKA LBR iiwa 7 (pybullet_data's kuka_iiwa/model.urdf) carrying the camera on its flange, standing on the table
# in front of the object, without a turntable: the views are those the arm reaches (docs/your-arm.md explains
# every key). Lengths in metres, angles in degrees unless the key says _rad.
urdf: pybullet_data://kuka_iiwa/model.urdf   # a path (relative to this file) or <python package>://<path>
arm_joints: [lbr_iiwa_joint_1, lbr_iiwa_joint_2, lbr_iiwa_joint_3, lbr_iiwa_joint_4, lbr_iiwa_joint_5,
             lbr_iiwa_joint_6, lbr_iiwa_joint_7]
tool_link: lbr_iiwa_link_7   # the flange
# the camera optical frame (z forward, x right, y down) on the flange: 7 cm out along the flange's z axis (its
# collision mesh ends at 4.5 cm; the housing, planning_scene.camera_box, fills the 5 cm behind the lens)
camera_mount: {xyz: [0.0, 0.0, 0.07], rpy_deg: [0.0, 0.0, 0.0]}
# the arm's base link in the workcell frame (origin on the object's vertical axis at the table top, z up): 0.95 m
# from the object, facing it. The camera then works between the base and the object (azimuths around 180), with
# the arm behind it, never in the image. Placed with an IK sweep (below): nearer, the views facing the base need
# the elbow folded tighter than joint 4's limit allows; farther, the sides run out of reach.
base: {xyz: [-0.95, 0.0, 0.0], yaw_deg: 0.0}
# hemisphere centre above the table (the cups' centre height, the simulation package's object sets: cups 0.05, figures 0.075;
# a driver parameter can override)
centre_height: 0.05
# reachability map without a turntable: the workcell azimuth sectors, the elevations and the radii the arm reaches
# (IK inside the joint limits within 1 cm / 1 degree, 24 restarts, collision-free in the planning scene below,
# core.collision). Measured with an IK sweep from the home configuration over azimuths 110-250 every 5 degrees:
# at radius 0.40 m every view of azimuths 125-235 is reachable at elevations 10, 20, 45 (120-240 at 30), 130-230 at
# 60; at radius 0.35 m the same at elevations 10, 35 and 60. An earlier coarser sweep (10 degrees, without the
# camera housing) found 130-230 from elevation 5 to 60 and only 150-210 at 70. The sector below keeps 5 degrees of
# margin at the low elevations (tests/arm/test_arm_iiwa.py checks views across it). The radius stops at 0.40 m:
# the reach tool (docs/results/reach) and the driver's IK (24 restarts) both miss azimuth 180 at elevations 15 and
# 20 at 0.45 m, where joint 4 would have to fold past its limit.
# home_azimuth_deg: the camera's azimuth at the home configuration (elevation 45).
reach: {azimuth_deg: [[130.0, 230.0]], elevation_deg: [10.0, 60.0], radius: [0.35, 0.40], home_azimuth_deg: 180.0}
# what every move is checked against (core.planning_scene): the table top, the object body (the cups are
# 10 cm tall, 4 cm in radius; the figures about 15 cm), the camera housing on the flange
planning_scene:
  table_height: 0.0
  table_margin: 0.01
  object_radius: 0.08
  object_height: 0.16
  object_margin: 0.03
  obstacles: []
  camera_box: [0.06, 0.06, 0.05]
  self_collision: true
  check_step_rad: 0.02
# joint velocity limits used to time trajectories: a fraction of the URDF's (10 rad/s in this URDF: 1 rad/s)
velocity_scale: 0.1
# how moves are planned and timed (core.motion; its velocity_scale is the one above unless given): accelerations,
# RRT-Connect's budget when the straight path is blocked, its seed
motion: {acceleration_rad_s2: 2.0, planning_time_s: 1.0, seed: 0}
# settle: every joint within this of its target and still (rad), and IK acceptance
settle_tolerance_rad: 0.01
# home_start_rad: the home configuration's first IK start, elbow up, reaching toward the object (from the
# mid-range start the IK lands on a flipped posture with joint 1 at its limit)
ik: {position_tol: 0.01, angle_tol_deg: 1.0, damping: 0.05, restarts: 24, seed: 0,
     home_start_rad: [0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0]}
