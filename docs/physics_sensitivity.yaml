script: scripts/calibrate_physics
command: scripts/calibrate_physics --trials 40 --seed 3 --sensitivity-only --parameters
  friction,pose_error_m,angle_error_deg,tilt_deg,tilt_axis_deg,compliance_offset_m,fit_friction_n_per_m,fit_scatter,load_moment_nm,slide_overshoot_m
  --out docs/physics_sensitivity.yaml
date: '2026-12-17T01:24:37+00:00'
trials_per_peg_and_value: 40
pegs:
- triangle
- square
- hexagon
- cylinder
seed: 3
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
  triangle: &id001
    rate: 0.025
    k_z_trend: 0.06666666666666667
    k_c_trend: 0.07142857142857142
  square: &id002
    rate: 0.125
    k_z_trend: 0.018181818181818188
    k_c_trend: 0.1476190476190476
  hexagon: &id003
    rate: 0.025
    k_z_trend: 0.06666666666666667
    k_c_trend: 0.0
  cylinder: &id004
    rate: 0.025
    k_z_trend: 0.06666666666666667
    k_c_trend: 0.0
sensitivity:
  friction:
    '0.2':
      triangle:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.14285714285714285
      square:
        rate: 0.175
        k_z_trend: 0.08484848484848484
        k_c_trend: 0.21904761904761905
      hexagon:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
    '0.3':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '0.45':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.07142857142857142
      square:
        rate: 0.1
        k_z_trend: 0.1090909090909091
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
  pose_error_m:
    '0.0002':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.07142857142857142
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
    '0.0005':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '0.0012':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.07142857142857142
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
      cylinder:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
  angle_error_deg:
    '0.2':
      triangle:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.14285714285714285
      square:
        rate: 0.2
        k_z_trend: 0.1515151515151515
        k_c_trend: 0.21904761904761905
      hexagon:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
    '0.5':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '1.0':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.07142857142857142
      square:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.004761904761904759
      hexagon:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
      cylinder:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
  tilt_deg:
    '0.0':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.07142857142857142
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
    '1.0':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '4.0':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.07142857142857142
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
  tilt_axis_deg:
    '0.0':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '45.0':
      triangle:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.004761904761904759
      square:
        rate: 0.15
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.21904761904761905
      hexagon:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
    '90.0':
      triangle:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.004761904761904759
      square:
        rate: 0.1
        k_z_trend: 0.1090909090909091
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
  compliance_offset_m:
    '0.0':
      triangle:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.004761904761904759
      square:
        rate: 0.275
        k_z_trend: 0.3090909090909091
        k_c_trend: 0.22857142857142854
      hexagon:
        rate: 0.075
        k_z_trend: 0.2
        k_c_trend: -0.13333333333333333
      cylinder:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
    '0.05':
      triangle:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.004761904761904759
      square:
        rate: 0.2
        k_z_trend: 0.17575757575757575
        k_c_trend: 0.15714285714285714
      hexagon:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
      cylinder:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
    '0.12':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
  fit_friction_n_per_m:
    '200.0':
      triangle:
        rate: 0.175
        k_z_trend: 0.3333333333333333
        k_c_trend: 0.15238095238095237
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.075
        k_z_trend: 0.2
        k_c_trend: 0.07142857142857142
      cylinder:
        rate: 0.1
        k_z_trend: 0.2
        k_c_trend: 0.07142857142857142
    '400.0':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '800.0':
      triangle:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
      square:
        rate: 0.075
        k_z_trend: 0.2
        k_c_trend: 0.07619047619047618
      hexagon:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
      cylinder:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
  fit_scatter:
    '0.0':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: -0.06666666666666667
      square:
        rate: 0.1
        k_z_trend: 0.1090909090909091
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
      cylinder:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
    '0.3':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '0.6':
      triangle:
        rate: 0.05
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.14285714285714285
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
  load_moment_nm:
    '0.3':
      triangle:
        rate: 0.1
        k_z_trend: 0.26666666666666666
        k_c_trend: 0.004761904761904759
      square:
        rate: 0.4
        k_z_trend: 0.41818181818181815
        k_c_trend: 0.09523809523809523
      hexagon:
        rate: 0.1
        k_z_trend: 0.26666666666666666
        k_c_trend: -0.06190476190476191
      cylinder:
        rate: 0.075
        k_z_trend: 0.2
        k_c_trend: -0.06666666666666667
    '1.0':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '2.0':
      triangle:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.14285714285714285
      square:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: 0.14285714285714285
      hexagon:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
  slide_overshoot_m:
    '0.0':
      triangle:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.07142857142857142
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
      cylinder:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: 0.0
    '0.001':
      triangle: *id001
      square: *id002
      hexagon: *id003
      cylinder: *id004
    '0.003':
      triangle:
        rate: 0.0
        k_z_trend: 0.0
        k_c_trend: 0.0
      square:
        rate: 0.125
        k_z_trend: 0.018181818181818188
        k_c_trend: 0.1476190476190476
      hexagon:
        rate: 0.025
        k_z_trend: 0.06666666666666667
        k_c_trend: -0.06666666666666667
      cylinder:
        rate: 0.05
        k_z_trend: 0.13333333333333333
        k_c_trend: -0.06666666666666667
fit_per_peg: []
trials: 3360
wall_s: 1444.6
