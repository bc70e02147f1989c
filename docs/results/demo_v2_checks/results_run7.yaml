- view: psl
  outcome: succeeded
  steps: 120
  final_position:
  - 0.44147475819935283
  - -0.002702768376872383
  - 0.11515073488104799
  final_orientation:
  - 0.0021895653862493716
  - 0.9999976028988331
  - 5.2285350271520925e-8
  - 6.666892465733618e-8
  image_stamp_ns: 1798211149042656197
  position_error_mm: 1.7896853772977284
  orientation_error_deg: 0.3649764090868778
  ssim: 0.7600008993831077
  message: PSL acquired at the last of 30 candidate(s); placed after the checks (792 sweep images)
  start_error:
  - 39.02605852903467
  - 135.01624456896138
- view: psap
  outcome: succeeded
  steps: 90
  final_position:
  - 0.4474974967774449
  - -0.0030989967620326363
  - 0.11513049889966148
  final_orientation:
  - 0.002582238946035743
  - 0.9999966660154542
  - -2.5323804643347665e-8
  - 3.221405905813565e-8
  image_stamp_ns: 1798211297576982158
  position_error_mm: 2.1603548954048906
  orientation_error_deg: 0.31997920522628326
  ssim: 0.6478370292473885
  message: PSAP acquired at the last of 11 candidate(s); placed after the checks (675 sweep images)
  start_error:
  - 31.224576662100795
  - 41.2358569667294
- view: tsp
  outcome: succeeded
  steps: 187
  final_position:
  - 0.43297269402720684
  - 0.0030979914574834812
  - 0.11299664161472663
  final_orientation:
  - 0.7191106349483588
  - 0.6948955998595507
  - -5.3174777987777844e-8
  - 2.7267630590028848e-8
  image_stamp_ns: 1798211593842769112
  position_error_mm: 3.139094498353775
  orientation_error_deg: 1.3463207752240665
  ssim: 0.40526246189732473
  message: TSP acquired at the last of 8 candidate(s); placed after the checks (1373 sweep images)
  start_error:
  - 45.28277942500347
  - 112.47055516699488
