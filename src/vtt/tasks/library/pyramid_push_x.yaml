# Node-force tracking on the pyramid (Fig. 9): a 10 N/s ramp to 30 N, then hold.
format: vtt-task/2
name: pyramid_push_x
description: The pyramid's node n4 pushes 30 N along x against a load cell (experiment 2, Fig. 11)
truss: pyramid
controller: paper
reference: {type: node_force_ramp, node: n4, axis: x, target: 30.0, rate: 10.0, settle: 1.5, hold: 3.0}
scene:
  load_cells: [n4]
