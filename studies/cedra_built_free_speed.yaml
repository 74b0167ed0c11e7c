# The built CEDRA with the speed profile free too, at cedra_built's mean speed: with half the
# braking power lost and the electronics drawing all the time, does the massless model's
# crawl-and-sprint survive (docs/model.md §17.5)?
name: cedra_built_free_speed
description: cedra_built with the speed profile free (same mean speed, 0.2 m/s).
rover: ../configs/cedra_built.yaml
terrain: ../configs/bump.yaml
objective: battery_energy
speed: {profile: free, mean: 0.2, accel: 0.2}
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
