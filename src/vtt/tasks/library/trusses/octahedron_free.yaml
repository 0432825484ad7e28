# The octahedron standing free on the floor (rolling tasks): its supports are only the
# controller's 3-2-1 frame (b0 in x, y, z; b1 in x and z; b2 in z), not pins.
format: vtt-truss/1
name: octahedron_free
nodes:
  b0:
    position: [0.0, 1.154700538379, 0.0]
    mass: 0.4
    support: pinned
  b1:
    position: [-1.0, -0.57735026919, 0.0]
    mass: 0.4
    support: [true, false, true]
  b2:
    position: [1.0, -0.57735026919, 0.0]
    mass: 0.4
    support: [false, false, true]
  t0:
    position: [1.0, 0.57735026919, 1.632993161855]
    mass: 0.4
  t1:
    position: [-1.0, 0.57735026919, 1.632993161855]
    mass: 0.4
  t2:
    position: [0.0, -1.154700538379, 1.632993161855]
    mass: 0.4
  g0:
    position: [0.14, 0.0, 0.45]
    mass: 0.4
  g1:
    position: [-0.14, 0.0, 0.45]
    mass: 0.4
members:
  m_b0_b1:
    nodes: [b0, b1]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_b1_b2:
    nodes: [b1, b2]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_b0_b2:
    nodes: [b0, b2]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t0_t1:
    nodes: [t0, t1]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t1_t2:
    nodes: [t1, t2]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t0_t2:
    nodes: [t0, t2]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t0_b0:
    nodes: [t0, b0]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t0_b2:
    nodes: [t0, b2]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t1_b0:
    nodes: [t1, b0]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t1_b1:
    nodes: [t1, b1]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t2_b1:
    nodes: [t2, b1]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t2_b2:
    nodes: [t2, b2]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_b0_g0:
    nodes: [b0, g0]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_b2_g0:
    nodes: [b2, g0]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t0_g0:
    nodes: [t0, g0]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_b0_g1:
    nodes: [b0, g1]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_b1_g1:
    nodes: [b1, g1]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
  m_t1_g1:
    nodes: [t1, g1]
    mass: 1.5
    length: [0.6, 2.4]
    force: [-150.0, 250.0]
