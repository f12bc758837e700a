# The paper's toy figures (section 6.2): one figure built from pybullet primitives in four variants (generator
# figures, avr_sim.objects.figure_parts; geometry version 3).
name: figures
description: "one toy figure: bare, with a flat quiver on its back, with a flat lantern on its front, with both (paper 6.2)"
generator: figures
centre_height_m: 0.075
default_radius_m: 0.40
classes: [bare, quiver, lamp, quiver_lamp]
