script: scripts/calibrate_physics
command: nice -n 5 .venv/bin/python scripts/calibrate_physics --trials 200 --seed
  1 --parameters '' --start fit_friction_n_per_m=400 --start load_moment_nm=1.0 --fit-per-peg
  5 --out docs/physics_calibration.yaml
date: '2026-12-17T00:58:22+00:00'
trials_per_peg_and_value: 200
pegs:
- triangle
- square
- hexagon
- cylinder
seed: 1
targets:
  success_rate:
    triangle: 0.0154
    square: 0.0985
    hexagon: 0.0276
    cylinder: 0.0224
  k_z_trend: positive
  k_c_trend: positive
chosen:
  friction: 0.3
  torsional_friction: 0.0005
  pose_error_m: 0.0005
  angle_error_deg: 0.5
  tilt_deg: 1.0
  tilt_axis_deg: 0.0
  compliance_offset_m: 0.12
  contact_timeconst_s: 0.002
  mass_kg: 4.0
  inertia_kgm2: 0.05
  peg_oversize_m: 0.0
  sine_rot_damping: 0.7
  fit_friction_n_per_m: 400.0
  load_moment_nm: 1.0
  fit_scatter: 0.3
  fit_factor_triangle: 2.0
  fit_factor_square: 0.3855527063519852
  fit_factor_hexagon: 2.0
  fit_factor_cylinder: 2.378414230005442
  slide_overshoot_m: 0.001
final:
  triangle:
    rate: 0.015
    k_z_trend: 0.05084745762711865
    k_c_trend: 0.047619047619047616
  square:
    rate: 0.1
    k_z_trend: 0.1774158045344486
    k_c_trend: 0.16483516483516483
  hexagon:
    rate: 0.025
    k_z_trend: 0.0847457627118644
    k_c_trend: 0.018925518925518924
  cylinder:
    rate: 0.025
    k_z_trend: 0.05084745762711865
    k_c_trend: -0.009768009768009768
sensitivity: {}
fit_per_peg:
- triangle:
    fit_factor: 1.0
    rate: 0.105
    k_z_trend: 0.23728813559322035
    k_c_trend: 0.12637362637362637
  square:
    fit_factor: 1.0
    rate: 0.05
    k_z_trend: 0.11864406779661017
    k_c_trend: 0.05067155067155067
  hexagon:
    fit_factor: 1.0
    rate: 0.08
    k_z_trend: 0.1864406779661017
    k_c_trend: 0.05677655677655677
  cylinder:
    fit_factor: 1.0
    rate: 0.125
    k_z_trend: 0.2542372881355932
    k_c_trend: 0.1391941391941392
- triangle:
    fit_factor: 2.0
    rate: 0.015
    k_z_trend: 0.05084745762711865
    k_c_trend: 0.047619047619047616
  square:
    fit_factor: 0.5
    rate: 0.09
    k_z_trend: 0.1904028175214616
    k_c_trend: 0.14896214896214896
  hexagon:
    fit_factor: 2.0
    rate: 0.025
    k_z_trend: 0.0847457627118644
    k_c_trend: 0.018925518925518924
  cylinder:
    fit_factor: 2.0
    rate: 0.035
    k_z_trend: 0.0847457627118644
    k_c_trend: -0.009768009768009768
- triangle:
    fit_factor: 1.4142135623730951
    rate: 0.055
    k_z_trend: 0.15254237288135594
    k_c_trend: 0.0409035409035409
  square:
    fit_factor: 0.3535533905932738
    rate: 0.11
    k_z_trend: 0.1813779440898085
    k_c_trend: 0.1807081807081807
  hexagon:
    fit_factor: 1.4142135623730951
    rate: 0.05
    k_z_trend: 0.15254237288135594
    k_c_trend: 0.03785103785103785
  cylinder:
    fit_factor: 2.8284271247461903
    rate: 0.0
    k_z_trend: 0.0
    k_c_trend: 0.0
- triangle:
    fit_factor: 1.681792830507429
    rate: 0.04
    k_z_trend: 0.11864406779661017
    k_c_trend: 0.009157509157509153
  square:
    fit_factor: 0.42044820762685725
    rate: 0.085
    k_z_trend: 0.1734536649790887
    k_c_trend: 0.1330891330891331
  hexagon:
    fit_factor: 1.681792830507429
    rate: 0.03
    k_z_trend: 0.0847457627118644
    k_c_trend: 0.006105006105006104
  cylinder:
    fit_factor: 2.378414230005442
    rate: 0.025
    k_z_trend: 0.05084745762711865
    k_c_trend: -0.009768009768009768
- triangle:
    fit_factor: 1.8340080864093424
    rate: 0.025
    k_z_trend: 0.0847457627118644
    k_c_trend: 0.0347985347985348
  square:
    fit_factor: 0.3855527063519852
    rate: 0.1
    k_z_trend: 0.1774158045344486
    k_c_trend: 0.16483516483516483
  hexagon:
    fit_factor: 1.8340080864093424
    rate: 0.025
    k_z_trend: 0.0847457627118644
    k_c_trend: 0.018925518925518924
  cylinder:
    fit_factor: 2.5936791093020193
    rate: 0.005
    k_z_trend: 0.0
    k_c_trend: 0.0
trials: 4000
wall_s: 784.0
note: 'Run with --start fit_factor_<peg>=1 for all four pegs as well (no effect: the
  bisection sets every factor) and --out to a scratch file, copied here.'
