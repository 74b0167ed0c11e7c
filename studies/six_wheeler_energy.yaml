# The baseline topology through the same machinery: the six-wheeler's wheelbase, middle arm
# and spring for the least motor energy over the bump.
name: six_wheeler_energy
description: Wheelbase, arm and spring free within ±30 %.
rover: ../configs/six_wheeler.yaml
terrain: ../configs/bump.yaml
objective: energy
nodes: 100
verify_factor: 10
design:
  l1: {lower: 0.56, upper: 1.04}
  l2: {lower: 0.42, upper: 0.78}
  l3: {lower: 0.056, upper: 0.104}
  l4: {lower: 0.182, upper: 0.338}
  l5: {lower: 0.07, upper: 0.13}
  l6: {lower: 0.315, upper: 0.585}
  l7: {lower: 0.21, upper: 0.39}
  k: {lower: 560, upper: 1040}
constraints:
  normal_force: {min: 0.0}
  friction: {mu: 0.6}
  motor: {enabled: true}
  clearance: {min: 0.02}
  wheel_gap: {min: 0.005}
  spring_stroke: {min: 0.05, max: 0.50}
  envelope: {length: 1.10, height: 0.60}
solver: {tol: 1.0e-6, max_iter: 500}
quick: {nodes: 30, tol: 1.0e-5, backoff: 0.08, max_iter: 300}
