# A Monte Carlo study of Prop. 3 (Sec. IV): the perturbed integrator x' = Psi(x, t) + delta_u
# under bounded disturbances, on a static ellipse, the static figure-eight of eq. (54) and the
# moving, deforming saddle of eq. (55). Once a run is inside the tube of radius
# G^-1(Delta_u / (v_r - v_m)) (eq. 32; eq. 53 for the arctan gain) it must stay there, and it
# must be inside after the time T of eq. (37).
#
#   curvefield sweep examples/sweep_prop3.yaml            the full study (1344 runs)
#   curvefield sweep examples/sweep_prop3.yaml --quick    its CI-sized form (288 runs, short runs)
name: prop3
curves:
  - name: ellipse
    params: {a: 3.0, b: 1.5}
    initial_points: [[3.6, 0.0], [0.0, -2.2], [-2.5, 0.3], [1.0, 1.0]]
  - name: figure_eight
    initial_points: [[6.7, 0.0, 5.2], [4.8, 3.5, 5.7], [-6.5, -0.4, 4.6], [0.3, 0.5, 6.6]]
  - name: deforming_saddle
    initial_points: [[5.6, 0.0, 10.5], [0.0, 5.5, 7.3], [-4.5, 0.3, 10.0], [0.4, -5.7, 6.6]]
gains: [arctan, rational]
kf: [1.0, 2.0]
v_r: [1.0, 1.5]
delta_u: [0.3, 0.6]
disturbance:
  - {model: random, fraction: 0.8}        # BoundedRandom: uniform in |delta_u| < 0.8 Delta_u, redrawn every step
  - {model: adversarial, fraction: 0.8}   # norm 0.8 Delta_u straight away from the curve: the worst case
seeds: 6            # realizations of the random disturbance per setting
seed: 0
duration: 30.0
dt: 0.02
quick:
  v_r: 1.0
  seeds: 2
  duration: 12.0
  dt: 0.1
