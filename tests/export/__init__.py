"""Tests of C code generation and MuJoCo."""
