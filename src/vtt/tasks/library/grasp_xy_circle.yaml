# Two-node grasp (nodes n3, n7, axis +y) of the paper's 20 cm wooden cube, handed over on a stand.
format: vtt-task/2
name: grasp_xy_circle
description: The double tetrahedron carries the 931 g cube along the paper's xy circle at a 60 N grasp
  (experiment 3, Tables 1-2)
truss: double_tetrahedron
controller: paper
reference:
  type: grasp
  nodes: [n3, n7]
  force: 60.0
  ramp_rate: 10.0
  settle: 1.0
  motion: {type: paper, name: xy_circle}
scene:
  objects:
  - {name: cube, size: [0.2, 0.2, 0.2], mass: 0.931, pads: true, stand: true}
