# Planar CEDRA (shrimp) rescue rover: the reference rover of DESIGN.md §3.
# SI units throughout: m, kg, kg·m², N/m, N·m, rad/s.
name: cedra
description: Reference CEDRA rover, six physical wheels reduced to four planar ones.

parameters:
  l1: 0.1500     # bogie half wheelbase (W2–W3 = 2·l1)
  l2: 0.3500     # wheel 1 centre → bogie pivot
  l3: 0.4500     # upper fork pivot P_a, body frame x
  l4: 0.1500     # upper fork pivot P_a, body frame y
  l5: 0.2102     # upper rocker length
  l6: 0.5000     # lower fork pivot P_b, body frame x
  l7: 0.0200     # lower fork pivot P_b, body frame y
  l8: 0.1718     # front wheel centre in the coupler frame, from A (x)
  l9: 0.1803     # lower rocker length
  l10: 0.1315    # coupler length A–B
  l11: 0.0646    # front wheel centre in the coupler frame, from A (y)
  l12: 0.1000    # spring point on the upper rocker, from P_a
  l13: 0.5000    # spring anchor in the body frame (x)
  l14: 0.3000    # spring anchor in the body frame (y)
  l15: 0.0000    # bogie pivot height above the axle line (0: virtual pivot)
  r: 0.10        # wheel radius
  k: 500.0       # spring stiffness, N/m
  l0: 0.18       # spring free length
  m_body: 20.0
  I_body: 0.8
  L1: 0.30       # body centre of mass in the body frame
  L2: 0.10
  m_fork: 3.0
  I_fork: 0.02
  m_wheel: 1.5   # per physical wheel unit (gearbox inertia included)
  I_wheel: 0.015

# Parameters that must be > 0 (offsets such as l4, l7, l11, l14, l15 may be zero or negative).
positive: [l1, l2, l3, l5, l6, l8, l9, l10, l12, l13, r, k, l0, m_body, I_body, m_fork, I_fork,
           m_wheel, I_wheel]

# Body angles (absolute, from +x, rad) with their flat-ground rest values as assembly guesses.
angles:
  psi: 0.0        # main body
  theta_b: 0.0    # bogie
  alpha: 0.0476   # upper rocker
  beta: -1.4182   # fork / coupler
  gamma: 0.0555   # lower rocker

root: w1             # wheel 1's centre is the origin of the body frame, on its path
reference_wheel: w2  # u is the speed of wheel 2's centre along its path

# The rim's width matters on soft soil only (docs/model.md §18.2): half the diameter, as on
# planetary rovers (Sojourner 0.08 of 0.13 m, MER 0.16 of 0.25 m); assumed, not the paper's.
# The tyre's radial stiffness and damping are MuJoCo's only (export-mujoco, validate-mujoco):
# the planar wheel is rigid, and 1e5 N/m sinks 0.5 mm under a wheel's 53 N (assumed, a small
# rubber tyre; 1000 N·s/m is about 0.7 of the critical damping of a wheel's share of the mass).
wheel: {radius: r, mass: m_wheel, inertia: I_wheel, width: 0.10,    # per physical wheel
        stiffness: 1.0e+5, damping: 1000.0}
wheels:              # rear to front; count = physical wheels a planar wheel stands for
  - {name: w1, centre: W1, carrier: psi, count: 1, x_guess: -0.20}
  - {name: w2, centre: W2, carrier: theta_b, count: 2, x_guess: 0.0}
  - {name: w3, centre: W3, carrier: theta_b, count: 2, x_guess: 0.30}
  - {name: w4, centre: W4, carrier: beta, count: 1, x_guess: 0.55}

points:              # name: [base, angle, [dx, dy]]  →  base + Λ(angle)·[dx, dy]
  P_m: [W1, psi, [l2, 0]]
  W2: [P_m, theta_b, [-l1, -l15]]
  W3: [P_m, theta_b, [l1, -l15]]
  P_a: [W1, psi, [l3, l4]]
  P_b: [W1, psi, [l6, l7]]
  A: [P_a, alpha, [l5, 0]]
  B: [A, beta, [l10, 0]]
  W4: [A, beta, [l8, l11]]
  B_rocker: [P_b, gamma, [l9, 0]]
  S_b: [W1, psi, [l13, l14]]
  S_a: [P_a, alpha, [l12, 0]]
  C_body: [W1, psi, [L1, L2]]
  C_fork: {mid: [A, W4]}

loops:
  four_bar: [B_rocker, B]

bodies:              # bogie, rockers and spring are massless (paper §IV.1)
  body: {angle: psi, mass: m_body, inertia: I_body, com: C_body}
  fork: {angle: beta, mass: m_fork, inertia: I_fork, com: C_fork}

springs:
  - {name: front, from: S_b, to: S_a, stiffness: k, free_length: l0}

motors: {stall_torque: 6.0, no_load_speed: 6.0, loss_coefficient: 0.11}
ground: {mu: 0.6, N_min: 0.0}
drive: {speed: 0.2, top_speed: 0.5, kp: 3.0, ki: 6.0}

links:               # drawn as polylines
  - [W1, P_m]
  - [W2, W3]
  - [W1, P_a, S_b, P_b, P_m]
  - [P_a, A]
  - [A, B, W4, A]
  - [P_b, B]

checks:              # what a design study keeps feasible (DESIGN.md §6)
  same_track: [[w2, w3], [w1, w4]]      # wheels that share a track and can collide
  clearance_points: [P_m, P_b, B]       # body and linkage points that must clear the ground
  transmission: [[A, B, P_b]]           # four-bar transmission angle at B

three_d:             # only for export-mujoco: the planar model has no width
  track: 0.55        # m between the left and right wheels of a pair
