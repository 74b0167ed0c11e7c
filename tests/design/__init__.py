"""Tests of the design NLP, studies, sweeps and comparisons."""
