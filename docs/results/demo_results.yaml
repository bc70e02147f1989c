- view: psl
  outcome: succeeded
  steps: 28
  final_position:
  - 0.4482056663281242
  - -0.0002478997712795239
  - 0.12387467948709024
  final_orientation:
  - 1.4933101622916345e-6
  - -0.9999999999879767
  - -5.0497531552008234e-8
  - 4.670560580166518e-6
  image_stamp_ns: 1797614832657001682
  position_error_mm: 0.9188585796814465
  orientation_error_deg: 0.0005619257692249263
  ssim: 0.9257773884284696
  message: PSL acquired at the last of 28 candidate(s)
- view: psap
  outcome: succeeded
  steps: 24
  final_position:
  - 0.4601715505937028
  - -0.0012417605962610075
  - 0.12282190956962398
  final_orientation:
  - -0.000012948327511686745
  - -0.9999999998868775
  - -2.0375239840095146e-7
  - 7.651426389329055e-6
  image_stamp_ns: 1797614836589560060
  position_error_mm: 1.2428453159708046
  orientation_error_deg: 0.0017236224612669053
  ssim: 0.953072548220403
  message: PSAP acquired at the last of 22 candidate(s)
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4391416972933103
  - 0.01547637133382248
  - 0.1235004902853904
  final_orientation:
  - -0.7250737965873889
  - -0.688563916866253
  - -0.009192229643293187
  - 0.007951402790611371
  image_stamp_ns: 1797614858257037784
  position_error_mm: 2.1036202097728482
  orientation_error_deg: 3.2702363590517947
  ssim: 0.7736152105051528
  message: TSP acquired at the last of 84 candidate(s)
