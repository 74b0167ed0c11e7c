# Planar CEDRA (shrimp) rescue rover as built: the reference rover of DESIGN.md §3 with its
# links made of aluminium tubes whose mass follows from the link lengths (DESIGN.md §11), a real
# coil spring, gearbox friction and a battery. At the reference lengths it weighs 32.0 kg, as
# cedra.yaml: the tubes and joints (1.298 kg) come off the body's and the fork's masses.
# SI units throughout: m, kg, kg·m², N/m, N·m, rad/s, Pa.
name: cedra_built
description: CEDRA with tube links, joint masses, a catalogue spring, gear friction and a battery.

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
  # Payload, batteries, electronics: 32 − 9 (wheels) − 2.9 (fork) − 1.2978072717 (structure).
  m_body: 18.802192728312
  I_body: 0.78   # cedra.yaml's 0.8 less roughly what the body's tubes now carry themselves
  L1: 0.30       # body centre of mass in the body frame
  L2: 0.10
  m_fork: 2.9    # the fork's non-tube parts (motor mount, brackets): 3.0 less its 94 g of tube
  I_fork: 0.019  # cedra.yaml's 0.02 less the fork tubes' share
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
# The tyre (MuJoCo only; the planar wheel is rigid): the same small rubber tyre as CEDRA's.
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

bodies:              # what is not tube: the tubes and joints are the structure's bodies below
  body: {angle: psi, mass: m_body, inertia: I_body, com: C_body}
  fork: {angle: beta, mass: m_fork, inertia: I_fork, com: C_fork}

# A generic catalogue-style compression spring seated between two cups: it may not extend past
# its free length (it would lift off its seats), and deflects at most about 50 % of its free
# length before it goes solid (DESIGN.md §11: 30–50 % for compression springs); 150 N is the
# largest force of such a part with k = 500 N/m.
springs:
  - name: front
    from: S_b
    to: S_a
    stiffness: k
    free_length: l0
    part: {max_extension: 0.0, max_compression: "0.5*l0", max_force: 150.0}

# The paper's motors, with a small planetary gearbox's losses at the wheel (assumed): a Coulomb
# torque of about 1 % of the stall torque and a viscous term of 0.01 N·m per rad/s.
motors: {stall_torque: 6.0, no_load_speed: 6.0, loss_coefficient: 0.11, friction_torque: 0.05,
         viscous_friction: 0.01}
# A small brushed drive returns about half of the braking power (DESIGN.md §11: 0 to about
# 0.7); 5 W for the on-board computer, sensors and radio (assumed).
battery: {regen_efficiency: 0.5, housekeeping_power: 5.0}
ground: {mu: 0.6, N_min: 0.0}
drive: {speed: 0.2, top_speed: 0.5, kp: 3.0, ki: 6.0}

links:               # drawn as polylines: the structure's members
  - [W2, W3]
  - [W1, P_m, P_b, S_b]
  - [P_b, P_a]
  - [P_a, A]
  - [B, A, W4]
  - [P_b, B]

checks:              # what a design study keeps feasible (DESIGN.md §6)
  same_track: [[w2, w3], [w1, w4]]      # wheels that share a track and can collide
  clearance_points: [P_m, P_b, B]       # body and linkage points that must clear the ground
  transmission: [[A, B, P_b]]           # four-bar transmission angle at B

three_d:             # only for export-mujoco: the planar model has no width
  track: 0.55        # m between the left and right wheels of a pair

# Links as members (DESIGN.md §11): each link is a tree of straight tubes between the points
# above, all on one rigid frame; its mass ρ·A·L, centre of mass and inertia follow the link
# lengths, so a design study sees what a longer link weighs.
structure:
  materials:
    # Aluminium 6061-T6 (DESIGN.md §11): kg/m³, Pa, Pa.
    al6061: {density: 2700, yield_strength: 276.0e6, youngs_modulus: 69.0e9}
  sections:          # common extruded tube sizes, m: outer diameter or side, wall
    tube25: {shape: round_tube, outer: 0.025, wall: 0.002}
    tube20: {shape: round_tube, outer: 0.020, wall: 0.0015}
    box20: {shape: square_tube, outer: 0.020, wall: 0.0015}
    box25: {shape: square_tube, outer: 0.025, wall: 0.002}
  links:
    # Two side bogies (wheels 2 and 3 each stand for a left and a right wheel).
    bogie: {points: [W2, P_m, W3], section: tube25, material: al6061, count: 2}
    upper_rocker: {points: [P_a, S_a, A], section: tube20, material: al6061}
    lower_rocker: {points: [P_b, B_rocker], section: tube20, material: al6061}
    fork: {members: [[A, B], [A, W4]], section: box20, material: al6061}
    # The chassis: a beam from wheel 1 to the bogie pivot and on to the lower fork pivot, a
    # mast from there up to the spring anchor, and a strut to the upper fork pivot.
    body: {members: [[W1, P_m], [P_m, P_b], [P_b, P_a], [P_b, S_b]], section: box25,
           material: al6061}
  joints:            # kg at each pivot: a pin with two small ball bearings in a housing
    P_m: 0.16        # both bogie pivots (80 g each)
    P_a: 0.05
    A: 0.05
    P_b: 0.05
    B_rocker: 0.05   # the four-bar's pin B, on the lower rocker's end
    S_a: 0.03        # spring cups and their bolts
    S_b: 0.03
