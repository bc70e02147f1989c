- view: psl
  outcome: succeeded
  steps: 27
  final_position:
  - 0.44919910465046176
  - -0.0002510410339260802
  - 0.12378674769281743
  final_orientation:
  - 6.276215727116795e-7
  - -0.9999999999947372
  - -5.103009801561022e-8
  - 3.1826260386116485e-6
  image_stamp_ns: 1797603585890035599
  position_error_mm: 0.27512527634599526
  orientation_error_deg: 0.0003717711242070678
  ssim: 0.9737655435996839
  message: PSL acquired at the last of 27 candidate(s)
- view: psap
  outcome: succeeded
  steps: 120
  final_position:
  - 0.46426422380848603
  - 0.0003918430874000384
  - 0.12222821313228645
  final_orientation:
  - 0.0003420224845779095
  - -0.9914647957776811
  - 0.003785279777761507
  - 0.13031927490262235
  image_stamp_ns: 1797603606923018468
  position_error_mm: 4.1033058596991
  orientation_error_deg: 14.98248902472481
  ssim: 0.5931442020892963
  message: PSAP acquired at the last of 72 candidate(s)
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4398022943786741
  - 0.01103975057243527
  - 0.12363975144691608
  final_orientation:
  - -0.7088121565621351
  - -0.7051468081387374
  - -0.011682494388661594
  - 0.014724978993011733
  image_stamp_ns: 1797603628156231348
  position_error_mm: 2.488689796961346
  orientation_error_deg: 2.174422117567959
  ssim: 0.8557524659050653
  message: TSP acquired at the last of 72 candidate(s)
