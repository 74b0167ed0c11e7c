# The second topology through the same machinery: a rocker-bogie's link dimensions for the
# least motor energy over the same bump (DESIGN.md §7).
name: rocker_bogie_energy
description: Bogie and rocker dimensions free within ±30 %.
rover: ../configs/rocker_bogie.yaml
terrain: ../configs/bump.yaml
objective: energy
nodes: 100
verify_factor: 10
design:
  l1: {lower: 0.406, upper: 0.754}
  l2: {lower: 0.098, upper: 0.182}
  l3: {lower: 0.112, upper: 0.208}
  l4: {lower: 0.154, upper: 0.286}
  l5: {lower: 0.098, upper: 0.182}
constraints:
  normal_force: {min: 0.0}
  friction: {mu: 0.6}
  motor: {enabled: true}
  clearance: {min: 0.02}
  wheel_gap: {min: 0.005}
  envelope: {length: 1.10, height: 0.60}
solver: {tol: 1.0e-6, max_iter: 500}
quick: {nodes: 30, tol: 1.0e-5, backoff: 0.08, max_iter: 300}   # coarser nodes need a larger back-off
