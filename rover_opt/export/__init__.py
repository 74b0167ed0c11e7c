"""A rover taken elsewhere: the traction controller as plain C, the MuJoCo model and its
validation run, and animations of a crossing.

- ``controller`` (the controller as one CasADi function) with ``qp_closed`` (its QP's closed
  forms); ``codegen`` (its C, harness and README written into a folder) and ``harness``
  (that folder compiled, run and checked against Python);
- ``mjcf`` (the 3D MuJoCo model) with ``rover.links`` (the description's rigid links) and
  ``mjcf_ground`` (the terrain as ground geoms); ``mujoco_rig`` (the model loaded in
  MuJoCo) and ``mujoco_run`` (the validation drive and its run folder);
- ``animate`` (GIFs of a crossing).
"""
