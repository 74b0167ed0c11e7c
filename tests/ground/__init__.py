"""Tests of terrains, envelopes and wheel-centre paths."""
