# The paper's single-member bench (Fig. 9a): an external load cell holds the free end n1.
format: vtt-task/2
name: bench_ramp
description: One spiral zipper on the test bench ramps to 50 N at 10 N/s and holds (experiment 1, Fig.
  10)
truss: trusses/spiral_zipper_bench.yaml
controller: none
reference: {type: member_force_ramp, member: m01, target: 50.0, rate: 10.0, settle: 0.6, hold: 5.0}
scene:
  load_cells: [n1]
