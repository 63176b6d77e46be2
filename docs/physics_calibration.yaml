script: scripts/calibrate_physics
command: nice -n 5 .venv/bin/python scripts/calibrate_physics --trials 200 --seed
  1 --parameters '' --start fit_friction_n_per_m=800 --start fit_scatter=0.3 --fit-per-peg
  5 --out docs/physics_calibration.yaml
date: '2026-12-17T00:16:06+00:00'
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
  fit_friction_n_per_m: 800.0
  load_moment_nm: 0.3
  fit_scatter: 0.3
  fit_factor_triangle: 2.0
  fit_factor_square: 0.8408964152537145
  fit_factor_hexagon: 1.2968395546510096
  fit_factor_cylinder: 1.4142135623730951
  slide_overshoot_m: 0.001
final:
  triangle:
    rate: 0.015
    k_z_trend: 0.05084745762711865
    k_c_trend: 0.003052503052503052
  square:
    rate: 0.085
    k_z_trend: 0.2542372881355932
    k_c_trend: 0.059829059829059825
  hexagon:
    rate: 0.025
    k_z_trend: 0.0847457627118644
    k_c_trend: -0.009768009768009768
  cylinder:
    rate: 0.02
    k_z_trend: 0.05084745762711865
    k_c_trend: -0.02564102564102564
sensitivity: {}
fit_per_peg:
- triangle:
    fit_factor: 1.0
    rate: 0.08
    k_z_trend: 0.2033898305084746
    k_c_trend: -0.04212454212454213
  square:
    fit_factor: 1.0
    rate: 0.065
    k_z_trend: 0.1864406779661017
    k_c_trend: 0.0695970695970696
  hexagon:
    fit_factor: 1.0
    rate: 0.065
    k_z_trend: 0.22033898305084745
    k_c_trend: 0.015262515262515264
  cylinder:
    fit_factor: 1.0
    rate: 0.095
    k_z_trend: 0.2711864406779661
    k_c_trend: 0.031135531135531136
- triangle:
    fit_factor: 2.0
    rate: 0.015
    k_z_trend: 0.05084745762711865
    k_c_trend: 0.003052503052503052
  square:
    fit_factor: 0.5
    rate: 0.2
    k_z_trend: 0.4745762711864407
    k_c_trend: 0.09706959706959706
  hexagon:
    fit_factor: 2.0
    rate: 0.0
    k_z_trend: 0.0
    k_c_trend: 0.0
  cylinder:
    fit_factor: 2.0
    rate: 0.0
    k_z_trend: 0.0
    k_c_trend: 0.0
- triangle:
    fit_factor: 1.4142135623730951
    rate: 0.015
    k_z_trend: 0.05084745762711865
    k_c_trend: 0.003052503052503052
  square:
    fit_factor: 0.7071067811865476
    rate: 0.13
    k_z_trend: 0.3559322033898305
    k_c_trend: 0.09768009768009767
  hexagon:
    fit_factor: 1.4142135623730951
    rate: 0.015
    k_z_trend: 0.05084745762711865
    k_c_trend: 0.003052503052503052
  cylinder:
    fit_factor: 1.4142135623730951
    rate: 0.02
    k_z_trend: 0.05084745762711865
    k_c_trend: -0.02564102564102564
- triangle:
    fit_factor: 1.189207115002721
    rate: 0.04
    k_z_trend: 0.13559322033898305
    k_c_trend: -0.003663003663003664
  square:
    fit_factor: 0.8408964152537145
    rate: 0.085
    k_z_trend: 0.2542372881355932
    k_c_trend: 0.059829059829059825
  hexagon:
    fit_factor: 1.189207115002721
    rate: 0.04
    k_z_trend: 0.13559322033898305
    k_c_trend: -0.006715506715506719
  cylinder:
    fit_factor: 1.189207115002721
    rate: 0.06
    k_z_trend: 0.1864406779661017
    k_c_trend: -0.048229548229548225
- triangle:
    fit_factor: 1.2968395546510096
    rate: 0.03
    k_z_trend: 0.1016949152542373
    k_c_trend: 0.021978021978021976
  square:
    fit_factor: 0.7711054127039704
    rate: 0.115
    k_z_trend: 0.3220338983050847
    k_c_trend: 0.1105006105006105
  hexagon:
    fit_factor: 1.2968395546510096
    rate: 0.025
    k_z_trend: 0.0847457627118644
    k_c_trend: -0.009768009768009768
  cylinder:
    fit_factor: 1.2968395546510096
    rate: 0.04
    k_z_trend: 0.11864406779661017
    k_c_trend: -0.05128205128205128
trials: 4000
wall_s: 989.1
note: The run chose the last bisection step's factors; the script now chooses, per
  peg, the measured step closest to the published rate (closest_fits), and 'chosen'
  and 'final' here were recomputed that way from this run's fit_per_peg history (no
  trial rerun).
