# The paper's xy-circle grasp with a scripted fault: 3 s in, the load cell of member m03
# (at grasp node n3) freezes at its reading. The module flags a sensor fault; the
# supervisor puts every module in hold within one control period of that state frame,
# and the run ends with a non-zero exit status.
format: vtt-task/2
name: grasp_stuck_load_cell
description: xy-circle grasp whose load cell m03 sticks at 3 s (supervisor test)
truss: double_tetrahedron
controller: paper
reference:
  type: grasp
  nodes: [n3, n7]
  force: 60.0
  motion: {type: paper, name: xy_circle}
duration: 6.0
scene:
  objects:
    - {name: cube, size: [0.2, 0.2, 0.2], mass: 0.931, pads: true, stand: true}
faults:
  - {type: load_cell_stuck, at: 3.0, member: m03}
supervisor: {policy: hold}
