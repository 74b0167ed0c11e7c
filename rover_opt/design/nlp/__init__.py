"""The design NLP (docs/model.md §8): link lengths, spring and other parameters as decision
variables of one CasADi NLP over the route, solved by Ipopt.

Its concerns, one module each: :mod:`.space` (free parameters, bounds, scaling, limits),
:mod:`.warmstart` (the initial design through the simulator), :mod:`.node` (one node's
block of the decision vector, its rows and exact derivatives), :mod:`.rows` (the registry of
constraint blocks with their bounds), :mod:`.problem` (the whole transcription and the
solve), :mod:`.solution` (the solution vector parsed) and :mod:`.diagnostics` (binding
constraints, sensitivities).
"""

from rover_opt.design.nlp.problem import OBJECTIVES, DesignProblem, DesignResult
from rover_opt.design.nlp.solution import DesignSolution
from rover_opt.design.nlp.space import DesignSpace, DesignVariable

__all__ = ["OBJECTIVES", "DesignProblem", "DesignResult", "DesignSolution", "DesignSpace",
           "DesignVariable"]
