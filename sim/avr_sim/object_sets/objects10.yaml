# The paper's ten everyday objects (section 6.3): meshes shipped with pybullet, scaled to about 11 cm, stood
# upright (rpy_deg), each with its own colour or texture.
name: objects10
description: ten everyday objects (pybullet_data meshes) on uniform, mild or heavy clutter (paper 6.3)
centre_height_m: 0.05
default_radius_m: 0.40
classes:
  - {name: duck, mesh: "pybullet_data:duck.obj", rpy_deg: [90, 0, 0], size_m: 0.11, rgba: [1, 1, 1, 1]}  # own texture
  - {name: teddy, mesh: "pybullet_data:teddy2_VHACD_CHs.obj", rpy_deg: [90, 0, 0], size_m: 0.11, rgba: [0.62, 0.4, 0.2, 1]}
  - {name: bunny, mesh: "pybullet_data:bunny.obj", rpy_deg: [90, 0, 0], size_m: 0.11, rgba: [0.92, 0.88, 0.84, 1]}
  - {name: mug, mesh: "pybullet_data:objects/mug.obj", size_m: 0.10, rgba: [0.2, 0.35, 0.9, 1]}
  - {name: lego, mesh: "pybullet_data:lego/lego.obj", rpy_deg: [90, 0, 0], size_m: 0.08, rgba: [0.9, 0.1, 0.1, 1]}
  # jenga's block is a unit cube in the OBJ: the block's proportions (non-uniform scale), standing upright
  - {name: jenga, mesh: "pybullet_data:jenga/jenga.obj", extent_m: [0.03, 0.018, 0.09], rgba: [1, 1, 1, 1]}  # wood texture
  - {name: soccerball, mesh: "pybullet_data:soccerball.obj", size_m: 0.09, rgba: [1, 1, 1, 1]}
  - {name: torus, mesh: "pybullet_data:torus/torus_textured.obj", size_m: 0.11, rgba: [0.1, 0.75, 0.25, 1]}
  - {name: shape_sorter, mesh: "pybullet_data:toys/shape_sorter.obj", size_m: 0.09, rgba: [0.6, 0.3, 0.85, 1]}
  - {name: blob, mesh: "pybullet_data:random_urdfs/000/000.obj", size_m: 0.11, rgba: [1.0, 0.55, 0.1, 1]}
