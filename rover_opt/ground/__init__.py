"""The ground: terrain profiles and their features (bumps, steps, ramps, ISO 8608 rough
ground, measured profiles), the exact envelope of a rolling wheel, and the wheel-centre path
that the kinematics follow."""
