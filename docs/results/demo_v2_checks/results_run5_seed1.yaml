- view: psl
  outcome: succeeded
  steps: 120
  final_position:
  - 0.44219251534943005
  - -0.00475204316665155
  - 0.11533108010377578
  final_orientation:
  - 0.0036824086725277404
  - 0.9999932199101974
  - 4.0255081302421206e-9
  - 6.435798117404854e-8
  image_stamp_ns: 1798145282579087278
  position_error_mm: 2.801774300041468
  orientation_error_deg: 0.19390841635061445
  ssim: 0.6036721342540153
  message: PSL acquired at the last of 82 candidate(s); placed after the checks (804 sweep images)
  start_error:
  - 32.71076140291839
  - 101.99730767939731
- view: psap
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4500373313134211
  - -0.007362297651737527
  - 0.11537629751575994
  final_orientation:
  - 0.021024546405653533
  - -0.9997789597948302
  - 6.21102033129728e-8
  - 5.879522615234263e-9
  image_stamp_ns: 1798145427078647182
  position_error_mm: 5.196651115491924
  orientation_error_deg: 3.025295399432458
  ssim: 0.5179844590522169
  message: PSAP acquired at the last of 1 candidate(s); placed after the checks (686 sweep images)
  start_error:
  - 55.949528010811406
  - 65.01122744034636
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4333054667716456
  - 0.00441638655357894
  - 0.11298547391843135
  final_orientation:
  - 0.7064789898215212
  - 0.7077340156730917
  - -5.182946461653453e-8
  - 1.6380100242928537e-8
  image_stamp_ns: 1798145617282320051
  position_error_mm: 2.597687295541816
  orientation_error_deg: 0.7175751566417342
  ssim: 0.43587887105039924
  message: TSP acquired at the last of 70 candidate(s); placed after the checks (883 sweep images)
  start_error:
  - 71.97138407154607
  - 88.79649329723632
