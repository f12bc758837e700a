# The paper's cups (section 6.1): identical white cups, a letter A/B centred at azimuth 90 degrees and a digit
# 1/2 at 270. Drawn by code (generator cups: the generated cup mesh, one imprint texture per class name
# "<letter><digit>"); see docs/your-objects.md for sets of your own meshes.
name: cups
description: identical cups, letter A/B at azimuth 90 deg, digit 1/2 at 270 deg (paper 6.1)
generator: cups
centre_height_m: 0.05  # half the cup's height (avr_sim.assets.CUP_HEIGHT)
default_radius_m: 0.40
classes: [A1, A2, B1, B2]
