# The paper's bump: h·exp(−(x/w)²) with h = w = 2.25·r (r = 0.10 m), centred at x = 0.
name: bump
features:
  - {type: bump, height: 0.225, width: 0.225, centre: 0.0}
