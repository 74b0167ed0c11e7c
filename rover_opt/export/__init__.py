"""A rover taken elsewhere: the traction controller as plain C, the MuJoCo model and its
validation run, and animations of a crossing."""
