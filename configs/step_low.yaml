# A step up of 0.8 wheel radii (8 cm for r = 0.10 m) at x = 0, rounded within 2 cm like
# configs/step.yaml: the highest step that the shrimp, the rocker-bogie and the six-wheeler all
# cross at 0.2 m/s with a traction controller and μ = 0.6 (the rocker-bogie needs μ ≈ 0.95 at
# 0.9 r), so a course with it is one every topology can be optimized for.
name: step_low
smoothing: 0.02
features:
  - {type: step, height: 0.08, at: 0.0}
