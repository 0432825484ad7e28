# Node-force tracking on the tetrahedron (Fig. 9): a 10 N/s ramp to 30 N, then hold.
format: vtt-task/2
name: tetrahedron_push_z
description: The tetrahedron's node n3 pushes 30 N along z against a load cell (experiment 2, Fig. 11)
truss: tetrahedron
controller: paper
reference: {type: node_force_ramp, node: n3, axis: z, target: 30.0, rate: 10.0, settle: 1.5, hold: 3.0}
scene:
  load_cells: [n3]
