format: vtt-truss/1
name: spiral_zipper_bench
nodes:
  n0: {position: [0.0, 0.0, 0.0], mass: 0.4, support: pinned}
  n1: {position: [0.0, 0.0, 1.0], mass: 0.4}
members:
  m01: {nodes: [n0, n1], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
