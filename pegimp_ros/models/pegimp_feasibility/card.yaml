format_version: 1
name: pegimp-feasibility
architecture: pegimp
input_order:
- k_x
- k_y
- k_z
- k_a
- k_b
- k_c
- zeta_t
- zeta_r
bounds:
  kind: renderable limits
  low:
  - 50.0
  - 50.0
  - 50.0
  - 5.0
  - 5.0
  - 5.0
  - 0.1
  - 0.1
  high:
  - 1000.0
  - 1000.0
  - 1000.0
  - 200.0
  - 200.0
  - 200.0
  - 0.9
  - 0.9
pegs:
- triangle
- square
- hexagon
- cylinder
peg_input: true
output: probability of success (final TCP z below -200 mm)
seed: 0
created: '2026-12-13T16:49:45+00:00'
torch_version: 2.13.0+cpu
version: 1.0.0
training_data:
  files:
  - name: parameters_triangle.txt
    sha256: 87a8cbb684763e762d0187cc0dbb10c7cf188134501c328cdc8c916d9a192121
  - name: parameters_square.txt
    sha256: 87df61a36d177d5e7a52ff9ab9b43ddcc0c0a4c67d3ac3919ad445c7efcff336
  - name: parameters_hex.txt
    sha256: 3b95dcb247cc96139027da94907ef5eaa281de0f18df564fa6fabb40bf42151f
  - name: parameters_cylinder.txt
    sha256: 834c15a2aba83a3a88e83b2518819dca3691fac474a332639d5d5fb718c287a1
  rows: 20996
  per_peg:
    triangle:
      rows: 5249
      successes: 81
      success_or_partial: 2159
    square:
      rows: 5249
      successes: 517
      success_or_partial: 1817
    hexagon:
      rows: 5249
      successes: 145
      success_or_partial: 1904
    cylinder:
      rows: 5249
      successes: 118
      success_or_partial: 1027
  source: default
training:
  epochs_run: 71
  best_epochs:
  - 51
  - 41
  - 55
  - 57
  - 28
  validation_bce:
  - 0.043099
  - 0.036877
  - 0.04054
  - 0.042191
  - 0.046765
  platt:
  - 0.9936977997801467
  - 0.05531027705026548
  folds: 5
  config:
    members: 5
    hidden: 32
    learning_rate: 0.001
    weight_decay: 0.001
    batch_size: 256
    max_epochs: 100
    patience: 12
    partial_weight: 0.5
    segments_per_bin: 2
    distill_weight: 0.5
    category_features: true
    category_pairs:
    - - 0
      - 1
    - - 2
      - 5
    teacher_increasing:
    - 2
    - 4
    - 5
  seconds: 23.41
  threads: 2
made_by: scripts/train_shipped_model --cv-report pegimp_ros/models/pegimp_feasibility/cv_report.json --no-progress
training_success_rate: 0.041007811011621265
metrics:
  protocol: 5-fold cross-validation stratified by peg and success on the development data (seed 0); metrics
    on the pooled out-of-fold predictions; ECE with 15 equal-width bins; the paper recipe ran 2048 epochs
    per fold
  methods:
    paper:
      out_of_fold:
        pooled:
          n: 20996.0
          positives: 861.0
          roc_auc: 0.9214172512082353
          average_precision: 0.36302105790843986
          accuracy: 0.9592779577062298
          brier: 0.03103313966611437
          ece: 0.008296921608550745
          precision_at_50: 0.56
          precision_at_100: 0.53
        triangle:
          n: 5249.0
          positives: 81.0
          roc_auc: 0.9699719068914114
          average_precision: 0.38310335170198956
          accuracy: 0.9841874642789102
          brier: 0.013664036804954665
          ece: 0.02824707425199635
          precision_at_50: 0.38
          precision_at_100: 0.37
        square:
          n: 5249.0
          positives: 517.0
          roc_auc: 0.9248452038959403
          average_precision: 0.6459999401813628
          accuracy: 0.9045532482377596
          brier: 0.06954689688398011
          ece: 0.05691280465250865
          precision_at_50: 0.92
          precision_at_100: 0.91
        hexagon:
          n: 5249.0
          positives: 145.0
          roc_auc: 0.9343314236298779
          average_precision: 0.320447426997805
          accuracy: 0.9723756906077348
          brier: 0.022211267294121647
          ece: 0.019191140660891885
          precision_at_50: 0.52
          precision_at_100: 0.46
        cylinder:
          n: 5249.0
          positives: 118.0
          roc_auc: 0.9502740074456032
          average_precision: 0.31750282836580684
          accuracy: 0.9759954277005144
          brier: 0.01871035768140107
          ece: 0.02160230610526881
          precision_at_50: 0.42
          precision_at_100: 0.37
      fold_roc_auc:
        mean: 0.9216898147456366
        std: 0.009174628988170931
      fold_average_precision:
        mean: 0.3710137874377629
        std: 0.0160670758119739
    boosting:
      out_of_fold:
        pooled:
          n: 20996.0
          positives: 861.0
          roc_auc: 0.9876882437276605
          average_precision: 0.8298174792358883
          accuracy: 0.9805200990664888
          brier: 0.014462368977539107
          ece: 0.0047038273706424254
          precision_at_50: 1.0
          precision_at_100: 0.98
        triangle:
          n: 5249.0
          positives: 81.0
          roc_auc: 0.9777858999350229
          average_precision: 0.7360788229646599
          accuracy: 0.9906648885502001
          brier: 0.006861580409163487
          ece: 0.002916618390104924
          precision_at_50: 0.84
          precision_at_100: 0.63
        square:
          n: 5249.0
          positives: 517.0
          roc_auc: 0.9816075904455611
          average_precision: 0.861727141811283
          accuracy: 0.9594208420651553
          brier: 0.0302294101142406
          ece: 0.01233511057513721
          precision_at_50: 1.0
          precision_at_100: 0.96
        hexagon:
          n: 5249.0
          positives: 145.0
          roc_auc: 0.9806466868446655
          average_precision: 0.6187152256194962
          accuracy: 0.9786626024004572
          brier: 0.015721218504032606
          ece: 0.005565980264258361
          precision_at_50: 0.8
          precision_at_100: 0.66
        cylinder:
          n: 5249.0
          positives: 118.0
          roc_auc: 0.9971624786525242
          average_precision: 0.9282357217394149
          accuracy: 0.9933320632501429
          brier: 0.005037266882719741
          ece: 0.0025321884895903356
          precision_at_50: 1.0
          precision_at_100: 0.92
      fold_roc_auc:
        mean: 0.9867808313106863
        std: 0.00423288861038505
      fold_average_precision:
        mean: 0.8333485368542399
        std: 0.01702497327329815
    pegimp:
      out_of_fold:
        pooled:
          n: 20996.0
          positives: 861.0
          roc_auc: 0.9914233972947414
          average_precision: 0.8626083430449901
          accuracy: 0.9826157363307296
          brier: 0.012664893119860106
          ece: 0.0026673165678745073
          precision_at_50: 1.0
          precision_at_100: 0.98
        triangle:
          n: 5249.0
          positives: 81.0
          roc_auc: 0.993659939609372
          average_precision: 0.8050807731172293
          accuracy: 0.9916174509430368
          brier: 0.005949805607247528
          ece: 0.0029561947979754575
          precision_at_50: 0.82
          precision_at_100: 0.66
        square:
          n: 5249.0
          positives: 517.0
          roc_auc: 0.9844267843449513
          average_precision: 0.8825112315300637
          accuracy: 0.9628500666793675
          brier: 0.027110574141783333
          ece: 0.007817580681703273
          precision_at_50: 0.98
          precision_at_100: 0.96
        hexagon:
          n: 5249.0
          positives: 145.0
          roc_auc: 0.9826207977515944
          average_precision: 0.6561696518557385
          accuracy: 0.980186702228996
          brier: 0.0142284614001057
          ece: 0.00511665102730139
          precision_at_50: 0.76
          precision_at_100: 0.71
        cylinder:
          n: 5249.0
          positives: 118.0
          roc_auc: 0.9992617159241434
          average_precision: 0.9711770587901662
          accuracy: 0.9958087254715183
          brier: 0.0033707313303038633
          ece: 0.0035280169275351513
          precision_at_50: 1.0
          precision_at_100: 0.96
      fold_roc_auc:
        mean: 0.9915634716228336
        std: 0.0015116789804772658
      fold_average_precision:
        mean: 0.8629834752391872
        std: 0.016551410357560952
ensemble:
  members: 5
  hidden: 32
  category_features: true
  category_pairs:
  - - 0
    - 1
  - - 2
    - 5
weights_sha256: 7d3fd691c2a1bff316ef9203f297a256ca4cf43b79dc7262b359ffeab37708e5
