"""Tests of simulation, mu_req, climbing and courses."""
