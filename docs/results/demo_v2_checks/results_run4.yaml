- view: psl
  outcome: succeeded
  steps: 120
  final_position:
  - 0.44147653073162774
  - -0.0026832974603723607
  - 0.11514911518804688
  final_orientation:
  - 0.002162396991310094
  - 0.9999976620168892
  - 5.074814692412291e-8
  - 6.90609251715316e-8
  image_stamp_ns: 1798144350164409901
  position_error_mm: 1.7818964758038947
  orientation_error_deg: 0.3680896851943903
  ssim: 0.7636245358103696
  message: PSL acquired at the last of 30 candidate(s); placed after the checks (792 sweep images)
  start_error:
  - 39.02605852903467
  - 135.01624456896138
- view: psap
  outcome: succeeded
  steps: 45
  final_position:
  - 0.4484875396403822
  - -0.001964620554927286
  - 0.11507382033780728
  final_orientation:
  - 0.011105754851159813
  - -0.9999383292029482
  - 3.5760866811871586e-8
  - 3.1125730887091687e-8
  image_stamp_ns: 1798144480830459211
  position_error_mm: 1.0057520974843164
  orientation_error_deg: 1.8885342451374518
  ssim: 0.8626825395909741
  message: PSAP acquired at the last of 25 candidate(s); placed after the checks (679 sweep images)
  start_error:
  - 31.224576662100795
  - 41.2358569667294
- view: tsp
  outcome: succeeded
  steps: 240
  final_position:
  - 0.433385389925691
  - 0.002923449881552468
  - 0.11313887845224983
  final_orientation:
  - 0.7161177467436278
  - 0.6979794931076607
  - -4.809548078946879e-8
  - 1.4342141376981698e-8
  image_stamp_ns: 1798144772364230603
  position_error_mm: 2.82077385639765
  orientation_error_deg: 0.8538728891325268
  ssim: 0.4511760114321226
  message: TSP acquired at the last of 112 candidate(s); placed after the checks (1365 sweep images)
  start_error:
  - 45.28277942500347
  - 112.47055516699488
