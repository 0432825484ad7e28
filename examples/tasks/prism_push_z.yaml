# A triangular prism (6 nodes, 12 members, its base pinned) pressing its top node n3 down
# at 30 N with the paper's controller. The members at n3 are force controlled; the other
# top nodes n4 and n5 are then held by five members for six coordinates: a mechanism,
# which the pre-flight refuses, naming n4 and n5, before anything moves.
format: vtt-task/2
name: prism_push_z
description: Press the prism's top node down at 30 N (refused by the pre-flight)
truss: prism.yaml
controller: paper
reference: {type: node_force_ramp, node: n3, axis: z, target: -30.0, rate: 10.0, settle: 1.5, hold: 3.0}
