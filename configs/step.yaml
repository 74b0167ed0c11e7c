# A sharp step up of the wheel radius (r = 0.10 m) at x = 0: the wheel-centre path is the
# envelope of the wheel circle (a corner where the wheel meets the edge, then an arc about it).
# Quasi-static metrics (traverse, climb) use that exact path; at speed (simulate, studies) it is
# rounded within 2 cm (about a soft tyre's give): with 1 mm, meeting the edge at 0.2 m/s is an
# impact that a rigid-wheel model turns into lift-off.
name: step
smoothing: 0.02
features:
  - {type: step, height: 0.10, at: 0.0}
