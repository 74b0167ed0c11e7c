# A rigid two-wheel cart: the simplest rover, for hand-derived force and moment balances on a
# step. Not conftest's cart_dict: its motors are strong enough (100 N·m) that no torque limit
# enters the hand balance, and r = 0.10 m like the shipped rovers.
name: cart
parameters:
  L: 0.5        # wheelbase
  a: 0.2        # centre of mass ahead of the rear axle
  h: 0.15       # and above it
  r: 0.1
  m_body: 10.0
  I_body: 0.5
  m_wheel: 0.5
  I_wheel: 0.005
positive: [L, r, m_body, I_body, m_wheel, I_wheel]
angles: {psi: 0.0}
root: w1
reference_wheel: w1
wheel: {radius: r, mass: m_wheel, inertia: I_wheel}
wheels:
  - {name: w1, centre: W1, carrier: psi, count: 1, x_guess: 0.0}
  - {name: w2, centre: W2, carrier: psi, count: 1, x_guess: 0.5}
points:
  W2: [W1, psi, [L, 0]]
  C_body: [W1, psi, [a, h]]
bodies:
  body: {angle: psi, mass: m_body, inertia: I_body, com: C_body}
motors: {stall_torque: 100.0, no_load_speed: 10.0, loss_coefficient: 0.1}
ground: {mu: 0.6, N_min: 0.0}
drive: {speed: 0.2, top_speed: 0.5}
links:
  - [W1, W2]
