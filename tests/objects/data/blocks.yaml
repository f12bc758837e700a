# Four blocks of one grey, meshes of their own (block_*.obj, no built-in set uses them): plain, with a bump on its
# front (+x), on its back (-x), on both. Like the cups, one view shows at most one side's bump, so a second view
# from the other side tells the classes apart (tests/objects/test_objects_sets.py).
name: blocks
description: four grey blocks, a bump on the front, the back, both or neither
centre_height_m: 0.05
classes:
  - {name: plain, mesh: block_plain.obj, size_m: 0.10, rgba: [0.8, 0.8, 0.8, 1]}
  - {name: front, mesh: block_front.obj, size_m: 0.10, rgba: [0.8, 0.8, 0.8, 1]}
  - {name: back, mesh: block_back.obj, size_m: 0.10, rgba: [0.8, 0.8, 0.8, 1]}
  - {name: both, mesh: block_both.obj, size_m: 0.10, rgba: [0.8, 0.8, 0.8, 1]}
