# A six-wheeler without a rocker or bogie: the baseline of the topology comparison. Front and rear
# axles are fixed to the body. A truly rigid six-wheeler is over-constrained in the plane (on
# uneven ground one wheel would lift), so the middle axle hangs on a sprung trailing arm: the
# least linkage that keeps three planar wheels on the ground with one degree of freedom.
# Three planar wheels, rear to front, each standing for two physical ones. SI units.
name: six_wheeler
description: Six-wheeler with fixed front and rear axles and a sprung trailing middle arm.

parameters:
  l1: 0.80      # rear → front wheel centre (wheelbase), body frame x
  l2: 0.60      # rear wheel centre → arm pivot, body frame x
  l3: 0.08      # arm pivot height above the axle line, body frame y
  l4: 0.26      # arm pivot → middle wheel centre (trailing, backwards)
  l5: 0.10      # spring point on the arm, from the pivot (backwards)
  l6: 0.45      # spring anchor on the body, x
  l7: 0.30      # spring anchor on the body, y
  r: 0.10
  k: 800.0      # spring stiffness, N/m
  l0: 0.32      # spring free length
  m_body: 23.0  # body with the arm; 32 kg in all with the wheels
  I_body: 1.0
  L1: 0.40      # centre of mass from the rear wheel centre, forwards
  L2: 0.15      # and up
  m_wheel: 1.5
  I_wheel: 0.015

positive: [l1, l2, l4, l5, r, k, l0, m_body, I_body, m_wheel, I_wheel]

angles:
  psi: 0.0        # body
  theta_a: 0.31   # middle arm (from +x; the wheel trails it)

root: w1             # the rear wheel centre is the body origin, on its path
reference_wheel: w2  # u is the speed of the middle wheel's centre along its path

# The rim's width matters on soft soil only (docs/model.md §18.2): half the diameter, as on
# planetary rovers (Sojourner 0.08 of 0.13 m, MER 0.16 of 0.25 m); assumed, not the paper's.
# The tyre (MuJoCo only; the planar wheel is rigid): the same small rubber tyre as CEDRA's.
wheel: {radius: r, mass: m_wheel, inertia: I_wheel, width: 0.10,    # per physical wheel
        stiffness: 1.0e+5, damping: 1000.0}
wheels:
  - {name: w1, centre: W1, carrier: psi, count: 2, x_guess: 0.0}
  - {name: w2, centre: W2, carrier: theta_a, count: 2, x_guess: 0.35}
  - {name: w3, centre: W3, carrier: psi, count: 2, x_guess: 0.80}

points:
  W3: [W1, psi, [l1, 0]]
  P_arm: [W1, psi, [l2, l3]]
  W2: [P_arm, theta_a, [-l4, 0]]
  S_a: [P_arm, theta_a, [-l5, 0]]
  S_b: [W1, psi, [l6, l7]]
  C_body: [W1, psi, [L1, L2]]

bodies:              # the arm is massless
  body: {angle: psi, mass: m_body, inertia: I_body, com: C_body}

springs:
  - {name: arm, from: S_b, to: S_a, stiffness: k, free_length: l0}

motors: {stall_torque: 6.0, no_load_speed: 6.0, loss_coefficient: 0.11}
ground: {mu: 0.6, N_min: 0.0}
drive: {speed: 0.2, top_speed: 0.5, kp: 3.0, ki: 6.0}

links:
  - [W1, W3]
  - [W1, S_b, P_arm, W3]
  - [P_arm, S_a, W2]
  - [S_a, S_b]

checks:
  same_track: [[w1, w2], [w2, w3]]
  clearance_points: [P_arm]

three_d:             # only for export-mujoco: the planar model has no width
  track: 0.60        # m between the left and right wheels; each side has its own middle arm
