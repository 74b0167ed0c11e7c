# cedra_energy with a side-slope constraint (docs/model.md §19): at every state over the bump
# the rover, its suspension locked, must stand on a plane tilted 56° sideways without tipping
# about its support polygon (its bogie pairs three_d.track = 0.55 m apart). CEDRA so stands
# on 53.5° as described and 48° at its energy optimum; the field's 30° does not bind it
# locked. With the suspension free (the re-run's tipover_side_slope_deg) a bogie wheel lifts
# far earlier; that constraint is not in the NLP yet.
name: cedra_side_slope
description: The energy study, standing on a 56° side slope (suspension locked) everywhere.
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
  stability: {side_slope_locked_deg: 56}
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
