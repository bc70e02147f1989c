- view: psl
  outcome: succeeded
  steps: 28
  final_position:
  - 0.44919712957684277
  - 0.0007256144090154752
  - 0.12377047130257535
  final_orientation:
  - -0.008700978014520747
  - -0.9999621457734361
  - -5.143141447233885e-7
  - 1.2294840706479144e-6
  image_stamp_ns: 1797557076092092990
  position_error_mm: 0.7343367262662354
  orientation_error_deg: 0.997071228583865
  ssim: 0.8899847451128867
  message: PSL acquired at the last of 26 candidate(s)
- view: psap
  outcome: succeeded
  steps: 120
  final_position:
  - 0.45812805592430483
  - 0.0006144606884473955
  - 0.12302373192589505
  final_orientation:
  - -0.0348741802669735
  - -0.9993917107584179
  - -3.99037498580356e-6
  - 1.4650279467120526e-6
  image_stamp_ns: 1797557094392364117
  position_error_mm: 2.1918300559631567
  orientation_error_deg: 3.997097212853887
  ssim: 0.8804915516107735
  message: PSAP acquired at the last of 119 candidate(s)
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.43903742816523916
  - 0.012745467776765699
  - 0.12353481478031147
  final_orientation:
  - -0.6989874085868959
  - -0.7149059590808539
  - -0.013067830939563287
  - 0.012462106651576812
  image_stamp_ns: 1797557115192480422
  position_error_mm: 0.6391034742404353
  orientation_error_deg: 2.4385147932301847
  ssim: 0.9567780494747754
  message: TSP acquired at the last of 81 candidate(s)
