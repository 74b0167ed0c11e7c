# Planar rocker-bogie (Sojourner / Curiosity family), DESIGN.md §7. Three planar wheels, rear to
# front; every planar wheel stands for two physical ones. The body is rigid with the rocker in
# the plane (the differential averages the two sides). SI units.
name: rocker_bogie
description: Rocker-bogie after Chrono's Curiosity model, scaled to r = 0.10 m.

parameters:
  l1: 0.58     # front wheel centre → bogie pivot, rocker frame x (backwards)
  l2: 0.14     # bogie pivot height above the front axle, rocker frame y
  l3: 0.16     # bogie pivot → middle wheel, bogie frame x
  l4: 0.22     # bogie pivot → rear wheel, bogie frame x (backwards)
  l5: 0.14     # bogie pivot height above the bogie axles
  l6: 0.31     # front wheel centre → rocker pivot on the body, x (backwards)
  l7: 0.22     # rocker pivot height above the front axle
  r: 0.10
  m_body: 23.0   # body with rocker
  I_body: 1.0
  L1: 0.39       # centre of mass from the front wheel centre, backwards
  L2: 0.15       # and up
  m_wheel: 1.5
  I_wheel: 0.015

positive: [l1, l3, l4, l6, r, m_body, I_body, m_wheel, I_wheel]

angles:
  psi: 0.0       # body + rocker (0: front and bogie-pivot frame level)
  theta_b: 0.0   # bogie

root: w3             # the rocker carries the front wheel; its centre is the body origin
reference_wheel: w2  # u is the speed of the middle wheel's centre along its path

# The rim's width matters on soft soil only (docs/model.md §18.2): half the diameter, as on
# planetary rovers (Sojourner 0.08 of 0.13 m, MER 0.16 of 0.25 m); assumed, not the paper's.
# The tyre (MuJoCo only; the planar wheel is rigid): the same small rubber tyre as CEDRA's.
wheel: {radius: r, mass: m_wheel, inertia: I_wheel, width: 0.10,    # per physical wheel
        stiffness: 1.0e+5, damping: 1000.0}
wheels:
  - {name: w1, centre: W1, carrier: theta_b, count: 2, x_guess: 0.0}
  - {name: w2, centre: W2, carrier: theta_b, count: 2, x_guess: 0.38}
  - {name: w3, centre: W3, carrier: psi, count: 2, x_guess: 0.80}

points:
  P_bogie: [W3, psi, [-l1, l2]]
  P_rocker: [W3, psi, [-l6, l7]]
  W2: [P_bogie, theta_b, [l3, -l5]]
  W1: [P_bogie, theta_b, [-l4, -l5]]
  C_body: [W3, psi, [-L1, L2]]

bodies:              # the bogie is massless
  body: {angle: psi, mass: m_body, inertia: I_body, com: C_body}

motors: {stall_torque: 6.0, no_load_speed: 6.0, loss_coefficient: 0.11}
ground: {mu: 0.6, N_min: 0.0}
drive: {speed: 0.2, top_speed: 0.5}

links:
  - [W3, P_rocker, P_bogie]
  - [W1, P_bogie, W2]

checks:
  same_track: [[w1, w2], [w2, w3]]
  clearance_points: [P_bogie]

three_d:             # only for export-mujoco: the planar model has no width
  track: 0.60        # m between the left and right wheels
  differential: P_rocker   # each side's rocker pivots here; the body pitches at their mean
