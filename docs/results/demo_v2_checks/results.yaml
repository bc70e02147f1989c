- view: psl
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4414792309519807
  - -0.0026712849267639767
  - 0.11514812062714877
  final_orientation:
  - 0.007216117885858136
  - 0.9999739634823753
  - 4.441802887841908e-8
  - 6.773099570058773e-8
  image_stamp_ns: 1798134465925055889
  position_error_mm: 1.7756505382881724
  orientation_error_deg: 0.2110310548662253
  ssim: 0.7690183449871095
  message: PSL acquired at the last of 31 candidate(s); placed after the checks (642 sweep images)
  start_error:
  - 39.02605852903467
  - 135.01624456896138
- view: psap
  outcome: succeeded
  steps: 39
  final_position:
  - 0.4485202287568285
  - -0.001972362866189199
  - 0.11507448082705143
  final_orientation:
  - -0.018609013016284662
  - 0.9998268373156273
  - -8.638284907184758e-8
  - 4.240600544864727e-6
  image_stamp_ns: 1798134567357418029
  position_error_mm: 0.9721536691190138
  orientation_error_deg: 2.748441271729178
  ssim: 0.8494339892233355
  message: PSAP acquired at the last of 20 candidate(s); placed after the checks (529 sweep images)
  start_error:
  - 31.224576662100795
  - 41.2358569667294
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.43638241108776876
  - 0.08175840463086645
  - 0.11070628442254735
  final_orientation:
  - 0.7038358484434606
  - 0.7103626527667919
  - -1.945780746162746e-8
  - 1.3470253965871875e-8
  image_stamp_ns: 1798134753924422122
  position_error_mm: 77.53699714877996
  orientation_error_deg: 1.1447411562896828
  ssim: 0.4292261871120878
  message: TSP acquired at the last of 7 candidate(s); placed after the checks (943 sweep images)
  start_error:
  - 45.28277942500347
  - 112.47055516699488
