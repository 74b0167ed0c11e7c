# The paper's bump in wheel radii: h·exp(−(x/w)²) with h = w = 2.25·r, centred at x = 0, for
# whichever rover crosses it (0.225 m for r = 0.10 m, as configs/bump.yaml; 0.45 m for 0.20 m).
name: bump_r
units: r
features:
  - {type: bump, height: 2.25, width: 2.25, centre: 0.0}
