script: scripts/calibrate_physics
command: scripts/calibrate_physics --trials 24 --parameters fit_friction_n_per_m,load_moment_nm,angle_error_deg,compliance_offset_m,slide_overshoot_m
  --out /tmp/p17/calib1.yaml
date: '2026-12-16T21:28:25+00:00'
trials_per_peg_and_value: 24
pegs:
- triangle
- square
- hexagon
- cylinder
seed: 0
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
  compliance_offset_m: 0.12
  contact_timeconst_s: 0.002
  mass_kg: 4.0
  inertia_kgm2: 0.05
  peg_oversize_m: 0.0
  sine_rot_damping: 0.7
  fit_friction_n_per_m: 800.0
  load_moment_nm: 0.3
  slide_overshoot_m: 0.005
final:
  triangle: &id009
    rate: 0.041666666666666664
    k_z_trend: 0.1
    k_c_trend: 0.14285714285714285
  square: &id010
    rate: 0.125
    k_z_trend: 0.3
    k_c_trend: -0.07936507936507936
  hexagon: &id011
    rate: 0.041666666666666664
    k_z_trend: 0.1
    k_c_trend: 0.14285714285714285
  cylinder: &id012
    rate: 0.041666666666666664
    k_z_trend: 0.1
    k_c_trend: 0.14285714285714285
sensitivity:
  fit_friction_n_per_m:
    '0.0':
      triangle:
        rate: 0.5833333333333334
        k_z_trend: -0.125
        k_c_trend: 0.04761904761904767
      square:
        rate: 0.3333333333333333
        k_z_trend: 0.04999999999999999
        k_c_trend: 0.3492063492063492
      hexagon:
        rate: 0.3333333333333333
        k_z_trend: -0.55
        k_c_trend: 0.20634920634920634
      cylinder:
        rate: 0.4583333333333333
        k_z_trend: -0.575
        k_c_trend: 0.380952380952381
    '400.0':
      triangle:
        rate: 0.25
        k_z_trend: 0.5
        k_c_trend: -0.30158730158730157
      square:
        rate: 0.125
        k_z_trend: 0.3
        k_c_trend: -0.07936507936507936
      hexagon:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      cylinder:
        rate: 0.125
        k_z_trend: 0.3
        k_c_trend: -0.07936507936507936
    '800.0':
      triangle: &id001
        rate: 0.16666666666666666
        k_z_trend: 0.4
        k_c_trend: -0.19047619047619047
      square: &id002
        rate: 0.125
        k_z_trend: 0.3
        k_c_trend: -0.07936507936507936
      hexagon: &id003
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      cylinder: &id004
        rate: 0.125
        k_z_trend: 0.3
        k_c_trend: -0.07936507936507936
  load_moment_nm:
    '0.0':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '0.1':
      triangle:
        rate: 0.16666666666666666
        k_z_trend: 0.4
        k_c_trend: -0.19047619047619047
      square:
        rate: 0.125
        k_z_trend: 0.3
        k_c_trend: -0.07936507936507936
      hexagon:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      cylinder:
        rate: 0.16666666666666666
        k_z_trend: 0.4
        k_c_trend: -0.19047619047619047
    '0.3':
      triangle: &id005
        rate: 0.16666666666666666
        k_z_trend: 0.4
        k_c_trend: -0.19047619047619047
      square: &id006
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      hexagon: &id007
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      cylinder: &id008
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
  angle_error_deg:
    '0.2':
      triangle:
        rate: 0.20833333333333334
        k_z_trend: 0.5
        k_c_trend: -0.30158730158730157
      square:
        rate: 0.125
        k_z_trend: 0.3
        k_c_trend: -0.07936507936507936
      hexagon:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      cylinder:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
    '0.5':
      triangle: *id005
      square: *id006
      hexagon: *id007
      cylinder: *id008
    '1.0':
      triangle:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: -0.2222222222222222
      square:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      hexagon:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
      cylinder:
        rate: 0.16666666666666666
        k_z_trend: 0.4
        k_c_trend: -0.19047619047619047
  compliance_offset_m:
    '0.0':
      triangle: *id005
      square: *id006
      hexagon: *id007
      cylinder: *id008
    '0.05':
      triangle:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      square:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      hexagon:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      cylinder:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
    '0.12':
      triangle: *id009
      square: *id010
      hexagon: *id011
      cylinder: *id012
  slide_overshoot_m:
    '0.0':
      triangle:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.14285714285714285
      square:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.031746031746031744
      hexagon:
        rate: 0.041666666666666664
        k_z_trend: 0.1
        k_c_trend: 0.14285714285714285
      cylinder:
        rate: 0.08333333333333333
        k_z_trend: 0.2
        k_c_trend: 0.2857142857142857
    '0.005':
      triangle: *id009
      square: *id010
      hexagon: *id011
      cylinder: *id012
trials: 960
wall_s: 418.9
