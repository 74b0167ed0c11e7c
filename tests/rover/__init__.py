"""Tests of descriptions, kinematics, dynamics, ground forces and traction."""
