# The paper's two-box transfer (vtt.control.sequences.octahedron_transfer) on piles 0.5 m apart.
format: vtt-task/2
name: octahedron_transfer
description: The octahedron moves two 309 g boxes from one pile onto another 0.5 m away at 12 N (experiment
  4, Fig. 15)
truss: octahedron
controller: paper
reference:
  type: grasp_sequence
  nodes: [g0, g1]
  opening: 0.06
  closing_time: 10.0
  sequence:
    format: vtt-task/1
    name: octahedron_transfer
    phases:
    - {type: move_to_pose, object_position: [0.0, 0.0, 0.45], duration: 30.0, control: length}
    - {type: grasp, force: 12.0, ramp_rate: 10.0}
    - {type: hold, duration: 5.0}
    - {type: move_by, delta: [0.0, 0.0, 0.08], duration: 10.0}
    - {type: move_by, delta: [0.0, 0.5, 0.0], duration: 52.0}
    - {type: move_by, delta: [0.0, 0.0, -0.4], duration: 42.5}
    - {type: release, ramp_rate: 10.0}
    - {type: hold, duration: 5.0}
    - {type: move_to_pose, object_position: [0.0, 0.0, 0.25], duration: 70.0, control: position}
    - {type: grasp, force: 12.0, ramp_rate: 10.0}
    - {type: hold, duration: 5.0}
    - {type: move_by, delta: [0.0, 0.0, 0.1], duration: 8.5}
    - {type: move_by, delta: [0.0, 0.5, 0.0], duration: 52.5}
    - {type: release, ramp_rate: 10.0}
    - {type: hold, duration: 5.0}
scene:
  objects:
  - {name: box1, size: [0.2, 0.2, 0.2], mass: 0.309, position: [0.0, 0.0, 0.45]}
  - {name: box2, size: [0.2, 0.2, 0.2], mass: 0.309, position: [0.0, 0.0, 0.25]}
  - {name: pile1, size: [0.2, 0.2, 0.19], mass: 1.0, position: [0.0, 0.0, 0.055], static: true, pads: false}
  - {name: pile2, size: [0.2, 0.2, 0.065], mass: 1.0, position: [0.0, 0.5, -0.0075], static: true, pads: false}
