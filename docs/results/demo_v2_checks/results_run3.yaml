- view: psl
  outcome: succeeded
  steps: 240
  final_position:
  - 0.44196983455446665
  - -0.002720428433034605
  - 0.11515105736702755
  final_orientation:
  - 0.01101508391003566
  - 0.9999393321229275
  - 6.049484599689946e-8
  - 6.969392881342474e-8
  image_stamp_ns: 1798135868333516512
  position_error_mm: 1.3371155117136293
  orientation_error_deg: 0.6463788438309328
  ssim: 0.8153342054152044
  message: PSL acquired at the last of 118 candidate(s); placed after the checks (949 sweep images)
  start_error:
  - 39.02605852903467
  - 135.01624456896138
- view: psap
  outcome: succeeded
  steps: 42
  final_position:
  - 0.44750355917518675
  - -0.0019685508934865316
  - 0.11506627668146044
  final_orientation:
  - -0.00986096126889799
  - 0.9999513795096024
  - -1.0824914809667726e-7
  - 7.725584408739934e-6
  image_stamp_ns: 1798135971367199037
  position_error_mm: 1.9747641138303453
  orientation_error_deg: 1.7458837842436146
  ssim: 0.740963612109023
  message: PSAP acquired at the last of 22 candidate(s); placed after the checks (529 sweep images)
  start_error:
  - 31.224576662100795
  - 41.2358569667294
- view: tsp
  outcome: aborted
  steps: 80
  final_position:
  - 0.438142284900771
  - 0.13450001345629023
  - 0.09250674253725658
  final_orientation:
  - -0.6976999609706916
  - -0.7135481103878171
  - -0.0023970646393319424
  - 0.06370331784597857
  image_stamp_ns: 0
  position_error_mm: 131.9819169758868
  orientation_error_deg: 7.553221766838173
  ssim: null
  message: 'probe coupling lost: 13 % non-zero pixels (< 30 %)'
  start_error:
  - 45.28277942500347
  - 112.47055516699488
