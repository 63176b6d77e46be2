script: scripts/loo_physics
command: scripts/loo_physics --grid 0,1,1.5 --out docs/physics_loo.yaml
settings:
  trials: 200
  seed: 1
  physics:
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
    slide_overshoot_m: 0.001
loss: sum over the fitted pegs of log((rate + 0.5/n) / published)^2
grid:
  square:
    '-1.0000':
      factor: 0.5
      n: 200
      success: 18
      rate: 0.09
      source: docs/physics_calibration.yaml
    '0.0000':
      factor: 1.0
      n: 200
      success: 10
      rate: 0.05
      source: docs/physics_calibration.yaml
    '0.5000':
      factor: 1.4142135623730951
      n: 200
      success: 7
      rate: 0.035
      source: simulated
      cpu_s: 74.6
      success_rows:
      - 1325
      - 1361
      - 1794
      - 1828
      - 1988
      - 4182
      - 5480
    '-1.5000':
      factor: 0.3535533905932738
      n: 200
      success: 22
      rate: 0.11
      source: docs/physics_calibration.yaml
    '-1.2500':
      factor: 0.42044820762685725
      n: 200
      success: 17
      rate: 0.085
      source: docs/physics_calibration.yaml
    '-1.3750':
      factor: 0.3855527063519852
      n: 200
      success: 20
      rate: 0.1
      source: docs/physics_calibration.yaml
    '1.0000':
      factor: 2.0
      n: 200
      success: 4
      rate: 0.02
      source: simulated
      cpu_s: 76.7
      success_rows:
      - 1325
      - 1361
      - 1794
      - 5480
    '1.5000':
      factor: 2.8284271247461903
      n: 200
      success: 2
      rate: 0.01
      source: simulated
      cpu_s: 72.2
      success_rows:
      - 1325
      - 1794
  triangle:
    '0.0000':
      factor: 1.0
      n: 200
      success: 21
      rate: 0.105
      source: docs/physics_calibration.yaml
    '0.5000':
      factor: 1.4142135623730951
      n: 200
      success: 11
      rate: 0.055
      source: docs/physics_calibration.yaml
    '1.0000':
      factor: 2.0
      n: 200
      success: 3
      rate: 0.015
      source: docs/physics_calibration.yaml
    '0.7500':
      factor: 1.681792830507429
      n: 200
      success: 8
      rate: 0.04
      source: docs/physics_calibration.yaml
    '0.8750':
      factor: 1.8340080864093424
      n: 200
      success: 5
      rate: 0.025
      source: docs/physics_calibration.yaml
    '1.5000':
      factor: 2.8284271247461903
      n: 200
      success: 2
      rate: 0.01
      source: simulated
      cpu_s: 91.1
      success_rows:
      - 6392
      - 6555
  hexagon:
    '0.0000':
      factor: 1.0
      n: 200
      success: 16
      rate: 0.08
      source: docs/physics_calibration.yaml
    '0.5000':
      factor: 1.4142135623730951
      n: 200
      success: 10
      rate: 0.05
      source: docs/physics_calibration.yaml
    '1.0000':
      factor: 2.0
      n: 200
      success: 5
      rate: 0.025
      source: docs/physics_calibration.yaml
    '0.7500':
      factor: 1.681792830507429
      n: 200
      success: 6
      rate: 0.03
      source: docs/physics_calibration.yaml
    '0.8750':
      factor: 1.8340080864093424
      n: 200
      success: 5
      rate: 0.025
      source: docs/physics_calibration.yaml
    '1.5000':
      factor: 2.8284271247461903
      n: 200
      success: 1
      rate: 0.005
      source: simulated
      cpu_s: 109.9
      success_rows:
      - 1343
  cylinder:
    '0.0000':
      factor: 1.0
      n: 200
      success: 25
      rate: 0.125
      source: docs/physics_calibration.yaml
    '1.0000':
      factor: 2.0
      n: 200
      success: 7
      rate: 0.035
      source: docs/physics_calibration.yaml
    '1.5000':
      factor: 2.8284271247461903
      n: 200
      success: 0
      rate: 0.0
      source: docs/physics_calibration.yaml
    '1.2500':
      factor: 2.378414230005442
      n: 200
      success: 5
      rate: 0.025
      source: docs/physics_calibration.yaml
    '1.3750':
      factor: 2.5936791093020193
      n: 200
      success: 1
      rate: 0.005
      source: docs/physics_calibration.yaml
reuse_check:
  peg: square
  factor: 0.5
  calibration_success: 18
  now_success: 18
  n: 200
  cpu_s: 70.2
cpu_s: 975.9358024559999
updated: '2026-12-24T02:54:38+00:00'
loo:
  triangle:
    factor: 1.681792830507429
    loss: 2.1922707249736706
    low: 1.0
    high: 2.8284271247461903
    at_edge: false
    fitted_on:
    - square
    - hexagon
    - cylinder
    predicted_rate: 0.039999999999999994
    published: 0.0154
    within_factor_2: false
  square:
    factor: 2.1112903567211143
    loss: 0.22338743518784376
    low: 1.0
    high: 2.8284271247461903
    at_edge: false
    fitted_on:
    - triangle
    - hexagon
    - cylinder
    predicted_rate: 0.018025615502274647
    published: 0.0985
    within_factor_2: false
  hexagon:
    factor: 1.9571441241754002
    loss: 2.4512980355355793
    low: 1.0
    high: 2.8284271247461903
    at_edge: false
    fitted_on:
    - triangle
    - square
    - cylinder
    predicted_rate: 0.025
    published: 0.0276
    within_factor_2: true
  cylinder:
    factor: 1.8945759815869656
    loss: 2.1192190068673904
    low: 1.0
    high: 2.8284271247461903
    at_edge: false
    fitted_on:
    - triangle
    - square
    - hexagon
    predicted_rate: 0.038762264449256664
    published: 0.0224
    within_factor_2: true
check:
  square:
    factor: 2.1112903567211143
    n: 200
    rows_seed: 0
    success: 8
    rate: 0.04
    cpu_s: 76.0
    slopes:
      k_x:
        slope: -7.115648005478514e-05
        p: 0.10987675097470427
      k_y:
        slope: 6.657184220689807e-07
        p: 0.9925387100942025
      k_z:
        slope: 0.00016098424369305163
        p: 0.050508284969656626
      k_A:
        slope: -0.00031816565296862896
        p: 0.38813196099782193
      k_B:
        slope: -0.00019909168845339058
        p: 0.65343092020515
      k_C:
        slope: -0.0002773241731328661
        p: 0.5809581341246178
    success_rows:
    - 525
    - 1365
    - 1372
    - 2102
    - 3533
    - 3597
    - 4294
    - 4981
  triangle:
    factor: 1.681792830507429
    n: 200
    rows_seed: 0
    success: 13
    rate: 0.065
    cpu_s: 93.1
    slopes:
      k_x:
        slope: -8.41912966335154e-05
        p: 0.20035129115024644
      k_y:
        slope: -6.391213043725431e-05
        p: 0.3611291754553424
      k_z:
        slope: 0.0002669872467463607
        p: 0.0032829712595402573
      k_A:
        slope: -0.0004789613497246455
        p: 0.12203595070531026
      k_B:
        slope: 7.037879378304907e-05
        p: 0.886917255738443
      k_C:
        slope: 0.0005869735661648731
        p: 0.3735291039183519
    success_rows:
    - 509
    - 552
    - 1365
    - 1800
    - 1948
    - 2064
    - 2102
    - 2736
    - 2799
    - 2829
    - 3623
    - 5075
    - 6451
  hexagon:
    factor: 1.9571441241754002
    n: 200
    rows_seed: 0
    success: 9
    rate: 0.045
    cpu_s: 99.4
    slopes:
      k_x:
        slope: 2.107619596063499e-07
        p: 0.9957457744917585
      k_y:
        slope: -3.161239157311763e-05
        p: 0.601409985304995
      k_z:
        slope: 0.00016029226011520593
        p: 0.0397820759560818
      k_A:
        slope: -0.00015119138844683067
        p: 0.5986609269126885
      k_B:
        slope: 6.2978786383040045e-06
        p: 0.9927926970839638
      k_C:
        slope: 0.0006494384149552514
        p: 0.18386973232630985
    success_rows:
    - 555
    - 653
    - 3558
    - 3623
    - 4205
    - 4267
    - 4981
    - 4992
    - 5075
  cylinder:
    factor: 1.8945759815869656
    n: 200
    rows_seed: 0
    success: 9
    rate: 0.045
    cpu_s: 212.9
    slopes:
      k_x:
        slope: -9.824749809341469e-06
        p: 0.854826336682983
      k_y:
        slope: -1.7020540728962513e-06
        p: 0.985927905404303
      k_z:
        slope: 0.00023602930764338002
        p: 0.03627889630443194
      k_A:
        slope: -7.622272709073479e-05
        p: 0.8760970344833879
      k_B:
        slope: -0.00023475342624278795
        p: 0.5716537088975486
      k_C:
        slope: 0.0008760122906272937
        p: 0.17928737790474658
    success_rows:
    - 725
    - 1365
    - 2063
    - 2829
    - 3508
    - 3534
    - 4293
    - 5075
    - 6557
comparison:
  triangle:
    shared_factor: 1.681792830507429
    predicted_rate_grid: 0.039999999999999994
    published: 0.0154
    per_peg_factor_rate: 0.033
    per_peg_factor_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: +
      k_B: +
      k_C: +
    robot_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: '-'
      k_B: +
      k_C: +
    per_peg_factor_same_as_robot: 5
    check_rate: 0.065
    check_n: 200
    check_within_factor_2: false
    check_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: '-'
      k_B: +
      k_C: +
    check_p:
      k_x: 0.20035129115024644
      k_y: 0.3611291754553424
      k_z: 0.0032829712595402573
      k_A: 0.12203595070531026
      k_B: 0.886917255738443
      k_C: 0.3735291039183519
    check_same_as_robot: 6
  square:
    shared_factor: 2.1112903567211143
    predicted_rate_grid: 0.018025615502274647
    published: 0.0985
    per_peg_factor_rate: 0.141
    per_peg_factor_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: +
      k_B: +
      k_C: +
    robot_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: +
      k_B: +
      k_C: +
    per_peg_factor_same_as_robot: 6
    check_rate: 0.04
    check_n: 200
    check_within_factor_2: false
    check_signs:
      k_x: '-'
      k_y: +
      k_z: +
      k_A: '-'
      k_B: '-'
      k_C: '-'
    check_p:
      k_x: 0.10987675097470427
      k_y: 0.9925387100942025
      k_z: 0.050508284969656626
      k_A: 0.38813196099782193
      k_B: 0.65343092020515
      k_C: 0.5809581341246178
    check_same_as_robot: 2
  hexagon:
    shared_factor: 1.9571441241754002
    predicted_rate_grid: 0.025
    published: 0.0276
    per_peg_factor_rate: 0.039
    per_peg_factor_signs:
      k_x: +
      k_y: '-'
      k_z: +
      k_A: '-'
      k_B: +
      k_C: '-'
    robot_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: '-'
      k_B: +
      k_C: +
    per_peg_factor_same_as_robot: 4
    check_rate: 0.045
    check_n: 200
    check_within_factor_2: true
    check_signs:
      k_x: +
      k_y: '-'
      k_z: +
      k_A: '-'
      k_B: +
      k_C: +
    check_p:
      k_x: 0.9957457744917585
      k_y: 0.601409985304995
      k_z: 0.0397820759560818
      k_A: 0.5986609269126885
      k_B: 0.9927926970839638
      k_C: 0.18386973232630985
    check_same_as_robot: 5
  cylinder:
    shared_factor: 1.8945759815869656
    predicted_rate_grid: 0.038762264449256664
    published: 0.0224
    per_peg_factor_rate: 0.023
    per_peg_factor_signs:
      k_x: '-'
      k_y: +
      k_z: +
      k_A: +
      k_B: +
      k_C: '-'
    robot_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: '-'
      k_B: +
      k_C: +
    per_peg_factor_same_as_robot: 3
    check_rate: 0.045
    check_n: 200
    check_within_factor_2: false
    check_signs:
      k_x: '-'
      k_y: '-'
      k_z: +
      k_A: '-'
      k_B: '-'
      k_C: +
    check_p:
      k_x: 0.854826336682983
      k_y: 0.985927905404303
      k_z: 0.03627889630443194
      k_A: 0.8760970344833879
      k_B: 0.5716537088975486
      k_C: 0.17928737790474658
    check_same_as_robot: 5
