"""Tests of the floor: run folders, compiled kernels."""
