# Soil presets for rover_opt.ground.soil (docs/model.md §18), in SI units: k_c in N/m^(n+1),
# k_phi in N/m^(n+2), cohesion in Pa, friction_angle in degrees, shear_modulus K in m.
# The tables quote k_c and k_phi in kN/m^(n+1) and kN/m^(n+2): multiplied by 1000 here.
soils:
  dry_sand:
    source: "Wong, Theory of Ground Vehicles, ch. 2 (dry sand, Land Locomotion Lab)"
    n: 1.10
    k_c: 990.0            # 0.99 kN/m^(n+1)
    k_phi: 1528430.0      # 1528.43 kN/m^(n+2)
    cohesion: 1040.0      # 1.04 kPa
    friction_angle: 28.0
    # Not in the table: assumed 1.5 cm, the middle of the 1-2.5 cm Wong gives for sands.
    shear_modulus: 0.015
  lete_sand:
    source: "Wong, Theory of Ground Vehicles (LETE sand)"
    n: 0.79
    k_c: 102000.0         # 102 kN/m^(n+1)
    k_phi: 5301000.0      # 5301 kN/m^(n+2)
    cohesion: 1300.0      # 1.3 kPa
    friction_angle: 31.1
    shear_modulus: 0.012  # about 1.2 cm (Wong)
  lunar_nominal:
    source: "Lunar Sourcebook (Heiken et al. 1991), nominal lunar regolith"
    n: 1.0
    k_c: 1400.0           # 1.4 kN/m^(n+1)
    k_phi: 820000.0       # 820 kN/m^(n+2)
    cohesion: 170.0       # 0.17 kPa
    friction_angle: 46.0
    # The 1.8 cm used with these values in the Apollo LRV mobility analyses (assumed here).
    shear_modulus: 0.018
  mars_ssa:
    source: "Scott et al. 2008, Mars soil simulant A (n, k_c, k_phi); c, phi and K assumed"
    n: 0.63
    k_c: 18700.0          # 18.7 kN/m^(n+1)
    k_phi: 763000.0       # 763 kN/m^(n+2)
    # Not given with the pressure-sinkage fit: assumed values typical of Martian drift and
    # sandy soils (c of 0-1 kPa, phi about 30 deg), K as for a loose sand.
    cohesion: 500.0
    friction_angle: 30.0
    shear_modulus: 0.015
  soft_sand:
    source: "Chrono SCM 'soft' preset: a soft worst-case sand"
    n: 1.1
    k_c: 0.0
    k_phi: 200000.0       # 200 kN/m^(n+2)
    cohesion: 0.0
    friction_angle: 30.0
    shear_modulus: 0.01   # 1 cm
