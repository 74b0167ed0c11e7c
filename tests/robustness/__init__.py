"""Tests of fuzzing, hostile input and interrupts."""
