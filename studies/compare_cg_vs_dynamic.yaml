# The paper's question: how good is a design optimized for a straight CG path (the authors'
# earlier kinematic criterion) when judged dynamically, against designs optimized for energy
# and for peak torque? Every design is scored on every metric by the simulator.
name: compare_cg_vs_dynamic
studies:
  - cedra_cg_straightness.yaml
  - cedra_energy.yaml
  - cedra_peak_torque.yaml
