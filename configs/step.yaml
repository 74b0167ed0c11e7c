# A sharp step up of the wheel radius (r = 0.10 m) at x = 0: the wheel-centre path is the
# envelope of the wheel circle (a kink where the wheel meets the edge, then an arc about it).
name: step
features:
  - {type: step, height: 0.10, at: 0.0}
