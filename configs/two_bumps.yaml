# A sum of features: a bump followed by a lower, wider one.
name: two_bumps
features:
  - {type: bump, height: 0.225, width: 0.225, centre: 0.0}
  - {type: bump, height: 0.12, width: 0.30, centre: 1.6}
