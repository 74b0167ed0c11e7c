# The energy study of the built CEDRA (docs/model.md §17): the battery's energy with gearbox
# friction, half the braking power regenerated and 5 W of electronics, link masses that follow
# the lengths, a real spring part, and stresses within yield / 2. The same ±30 % box as
# cedra_energy; the spring's free length is free too (the part's deflection scales with it).
name: cedra_built
description: "The energy study on the built rover: battery energy, masses, spring part, stress."
rover: ../configs/cedra_built.yaml
terrain: ../configs/bump.yaml
objective: battery_energy
nodes: 100
verify_factor: 10
design:
  l1: {lower: 0.105, upper: 0.195}
  l2: {lower: 0.245, upper: 0.455}
  l3: {lower: 0.315, upper: 0.585}
  l4: {lower: 0.105, upper: 0.195}
  l5: {lower: 0.147, upper: 0.273}
  l6: {lower: 0.35, upper: 0.65}
  l7: {lower: -0.03, upper: 0.05}
  l8: {lower: 0.120, upper: 0.223}
  l9: {lower: 0.126, upper: 0.234}
  l10: {lower: 0.092, upper: 0.171}
  l11: {lower: 0.045, upper: 0.084}
  l12: {lower: 0.07, upper: 0.13}
  l13: {lower: 0.35, upper: 0.65}
  l14: {lower: 0.21, upper: 0.39}
  l15: {lower: -0.05, upper: 0.05}
  k: {lower: 350, upper: 650}
  l0: {lower: 0.126, upper: 0.234}
constraints:
  normal_force: {min: 0.0}
  friction: {mu: 0.6}
  motor: {enabled: true}
  clearance: {min: 0.02}
  wheel_gap: {min: 0.005}
  transmission: {min_deg: 20}
  envelope: {length: 1.10, height: 0.60}
  spring_part: {share: 1.0}     # the catalogue spring's deflection and force (the rover file)
  structure: {safety_factor: 2.0}
  mass: {max: 33.0}
solver: {tol: 1.0e-6, max_iter: 500, backoff: 0.04}   # the transmission angle dips 0.6° between 100 nodes at 0.02
quick: {nodes: 30, tol: 1.0e-5, backoff: 0.08, max_iter: 300}   # coarser nodes need a larger back-off
