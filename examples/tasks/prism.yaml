format: vtt-truss/1
name: prism
nodes:
  n0: {position: [0.0, 0.692820323028, 0.0], mass: 0.4, support: pinned}
  n1: {position: [-0.6, -0.346410161514, 0.0], mass: 0.4, support: pinned}
  n2: {position: [0.6, -0.346410161514, 0.0], mass: 0.4, support: pinned}
  n3: {position: [0.0, 0.692820323028, 1.0], mass: 0.4}
  n4: {position: [-0.6, -0.346410161514, 1.0], mass: 0.4}
  n5: {position: [0.6, -0.346410161514, 1.0], mass: 0.4}
members:
  m01: {nodes: [n0, n1], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m12: {nodes: [n1, n2], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m02: {nodes: [n0, n2], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m34: {nodes: [n3, n4], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m45: {nodes: [n4, n5], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m35: {nodes: [n3, n5], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m03: {nodes: [n0, n3], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m14: {nodes: [n1, n4], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m25: {nodes: [n2, n5], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m04: {nodes: [n0, n4], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m15: {nodes: [n1, n5], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
  m23: {nodes: [n2, n3], mass: 1.5, length: [0.6, 2.4], force: [-150.0, 250.0]}
