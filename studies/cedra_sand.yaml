# Minimize the drive's lost energy across a 4 cm bump of LETE sand (docs/model.md §18.4): the
# copper loss and the soil's compaction and slip losses, with every wheel's slip within the
# rover's ground.max_slip and its motor within its limit, the wheels' slips and entry angles
# unknowns of the NLP. The same design box as cedra_energy.yaml, which crosses rigid ground.
name: cedra_sand
description: All fifteen link dimensions and the spring stiffness free within ±30 %, on sand.
rover: ../configs/cedra.yaml
terrain: ../configs/sand_bump.yaml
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
  normal_force: {min: 0.0}
  motor: {enabled: true}
  clearance: {min: 0.02}
  wheel_gap: {min: 0.005}
  transmission: {min_deg: 20}
  spring_stroke: {min: 0.05, max: 0.30}
  envelope: {length: 1.10, height: 0.60}
solver: {tol: 1.0e-6, max_iter: 500}
quick: {nodes: 30, tol: 1.0e-5, backoff: 0.08, max_iter: 300}   # coarser nodes need a larger back-off
