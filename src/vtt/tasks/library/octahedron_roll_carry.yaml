# The octahedron rolls toward a goal 2.2 m away while its internal nodes hold a 309 g box at
# 12 N, as in the paper's transfer: the grasp nodes' members in force mode, the shell's in
# length mode (docs/locomotion.md).
format: vtt-task/2
name: octahedron_roll_carry
description: The octahedron rolls toward a goal 2.2 m away carrying a 309 g box at 12 N
truss: trusses/octahedron_free.yaml
controller: paper
reference:
  type: roll
  goal: [-1.0, 2.0]
  nodes: [g0, g1]
  shell: [b0, b1, b2, t0, t1, t2]
  force: 12.0
  carry_mass: 0.309
  max_steps: 2
scene:
  objects:
  - {name: box, size: [0.2, 0.2, 0.2], mass: 0.309, position: [0.0, 0.0, 0.45], stand: true}
