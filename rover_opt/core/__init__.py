"""The floor everything stands on: errors, reading and checking config files, CasADi
expression helpers, Ctrl-C and progress, run folders written atomically, and the cache of
compiled CasADi functions. Imports nothing else of rover_opt."""
