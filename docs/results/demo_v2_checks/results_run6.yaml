- view: psl
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4414768552878032
  - -0.0026754068382769743
  - 0.11514845770745297
  final_orientation:
  - 0.0021736546850267056
  - 0.9999976376098605
  - 5.871424592576628e-8
  - 7.037580481419611e-8
  image_stamp_ns: 1798191910882767699
  position_error_mm: 1.779167041774457
  orientation_error_deg: 0.366799645509334
  ssim: 0.7649969554346614
  message: PSL acquired at the last of 30 candidate(s); placed after the checks (792 sweep images)
  start_error:
  - 39.02605852903467
  - 135.01624456896138
- view: psap
  outcome: succeeded
  steps: 141
  final_position:
  - 0.4472450711810859
  - -0.0023493728135129503
  - 0.11508458710576958
  final_orientation:
  - 0.006298703912604428
  - 0.9999801629677567
  - -8.471538724107497e-9
  - 9.088077907378737e-9
  image_stamp_ns: 1798192126350271147
  position_error_mm: 2.223542322542156
  orientation_error_deg: 0.10590075322259193
  ssim: 0.6923266222699618
  message: PSAP acquired at the last of 21 candidate(s); placed after the checks (1033 sweep images)
  start_error:
  - 31.224576662100795
  - 41.2358569667294
- view: tsp
  outcome: succeeded
  steps: 80
  final_position:
  - 0.4342622425186994
  - 0.004219227038367168
  - 0.11334334699855558
  final_orientation:
  - 0.7129897541761087
  - 0.7011744507894511
  - -5.5759526905706654e-8
  - 2.6259020063429113e-8
  image_stamp_ns: 1798192390650774847
  position_error_mm: 1.5750293277655711
  orientation_error_deg: 0.3415047550988468
  ssim: 0.5953647975741727
  message: TSP acquired at the last of 26 candidate(s); placed after the checks (1320 sweep images)
  start_error:
  - 45.28277942500347
  - 112.47055516699488
