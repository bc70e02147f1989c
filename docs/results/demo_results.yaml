- view: psl
  outcome: succeeded
  steps: 24
  final_position:
  - 0.4492033883578627
  - -0.00025001279890740603
  - 0.12378631665298945
  final_orientation:
  - -0.008707509225150182
  - -0.9999620889204351
  - -4.537249057691018e-7
  - 2.1835707314236625e-6
  image_stamp_ns: 1797565913484403818
  position_error_mm: 0.2759817987950628
  orientation_error_deg: 0.9978196995775932
  ssim: 0.965277342448456
  message: PSL acquired at the last of 24 candidate(s)
- view: psap
  outcome: succeeded
  steps: 120
  final_position:
  - 0.46335087833961586
  - -0.0004979004107650343
  - 0.12237597292646823
  final_orientation:
  - -0.008699855924274042
  - -0.9990110176990875
  - -0.0003802393565144588
  - 0.043602229768235946
  image_stamp_ns: 1797565935250903189
  position_error_mm: 3.1985337959146536
  orientation_error_deg: 5.096801085501772
  ssim: 0.8685620803936555
  message: PSAP acquired at the last of 107 candidate(s)
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4383633014770442
  - 0.014793970005175308
  - 0.12350212526223867
  final_orientation:
  - -0.6811639595416075
  - -0.7308303631417984
  - 0.029174623033091485
  - 0.03242656168180186
  image_stamp_ns: 1797565958950588588
  position_error_mm: 1.5365725727925077
  orientation_error_deg: 6.420502825676595
  ssim: 0.44930961165514305
  message: TSP acquired at the last of 33 candidate(s)
