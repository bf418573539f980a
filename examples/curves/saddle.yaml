# The moving, deforming saddle of eq. (55) of Rezende, Goncalves and Pimenta (T-RO 2022),
# flown by the quadrotor of Sec. VI-C2: r(s, t) = R_z(omega1 t) [c1 cos s, c2 sin s,
# h0 + c3 cos(omega2 t) cos(s)^2], in metres and seconds. Load it with
#     curvefield.load_curve("examples/curves/saddle.yaml")
version: 1
type: formula
name: deforming saddle (eq. 55)
params:
  c1: 5.0        # m, semi-axis along x
  c2: 5.0        # m, semi-axis along y
  c3: 3.5        # m, height of the saddle's wings
  omega1: 0.05   # rad/s, rotation about z
  omega2: 0.025  # rad/s, the wings' flapping
  h0: 7.0        # m, mean height
r:
  x: cos(omega1*t)*c1*cos(s) - sin(omega1*t)*c2*sin(s)
  y: sin(omega1*t)*c1*cos(s) + cos(omega1*t)*c2*sin(s)
  z: h0 + c3*cos(omega2*t)*cos(s)**2
s_range: [0, 2*pi]
closed: true
