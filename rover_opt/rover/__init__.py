"""A rover: its description (bodies, joints, loops, spring, motors, from YAML), the
closed-chain kinematics over a ground path, Kane's equations of motion (eq. 54), the ground
forces, and traction control (the eq. 69 QP)."""
