# Which topology for soft ground? The shrimp (CEDRA), the rocker-bogie and the six-wheeler,
# each brought to 32 kg and r = 0.10 m as in compare_topologies.yaml, each optimized on the
# sand bump (a 4 cm bump of LETE sand: docs/model.md §18.4) for the drive's lost energy with
# the soil's losses, and for the deepest rut. Every design, the initial ones too, is then
# scored on the same sand crossing (the soil columns) and on sharp steps.
name: compare_topologies_sand
description: Shrimp vs rocker-bogie vs six-wheeler, each at its own optimum on sand.
studies:
  - cedra_energy.yaml
  - rocker_bogie_energy.yaml
  - six_wheeler_energy.yaml
normalize: {total_mass: 32.0, wheel_radius: 0.10, mass: m_body}
common:
  terrain: ../configs/sand_bump.yaml
  nodes: 40
  solver: {backoff: 0.05}
  quick: {nodes: 30, tol: 1.0e-5, backoff: 0.08, max_iter: 300}
objectives:
  energy: {}                 # the drive's lost energy across the sand
  sinkage: {}                # the deepest rut any wheel digs
climb: {mu: 0.6}
soil: {terrain: ../configs/sand_bump.yaml}
