# cedra_energy with the Mars rovers' side-slope requirement (docs/model.md §19): at every
# state over the bump the rover must stand on a plane tilted 30° sideways before a wheel of
# a pair lifts, its suspension free (its bogie pairs three_d.track = 0.55 m apart). CEDRA
# as described manages only 28.5° where one bogie wheel carries little on the bump, and its
# energy optimum 29.4°. (`side_slope_locked_deg` holds the support polygon instead, the
# suspension locked: 53.5° as described.)
name: cedra_side_slope
description: The energy study, standing on a 30° side slope everywhere (suspension free).
rover: ../configs/cedra.yaml
terrain: ../configs/bump.yaml
objective: energy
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
constraints:
  stability: {side_slope_deg: 30}
  normal_force: {min: 0.0}
  friction: {mu: 0.6}
  motor: {enabled: true}
  clearance: {min: 0.02}
  wheel_gap: {min: 0.005}
  transmission: {min_deg: 20}
  spring_stroke: {min: 0.05, max: 0.30}
  envelope: {length: 1.10, height: 0.60}
solver: {tol: 1.0e-6, max_iter: 500}
quick: {nodes: 30, tol: 1.0e-5, backoff: 0.08, max_iter: 300}   # coarser nodes need a larger back-off
