"""Choosing a design: limits and geometric checks, the speed specification, the design NLP
(:mod:`.nlp`), its verification by the simulator, studies (:mod:`.study`), Pareto sweeps,
comparisons, and the executors that run them in processes or on dask."""
