- view: psl
  outcome: no candidate
  steps: 120
  final_position:
  - 0.419281786237963
  - -0.00981121056483841
  - 0.1221341747325273
  final_orientation:
  - -0.9872244277575629
  - -0.15933590063400524
  - -2.6431971856052184e-7
  - 2.798775509140586e-6
  image_stamp_ns: 1797738223849958059
  position_error_mm: 29.58878479022589
  orientation_error_deg: 161.66329673469647
  ssim: 0.2642544245899205
  message: no PSL candidate within 120 steps
  start_error:
  - 35.02762552883064
  - 135.63212688960775
- view: psap
  outcome: succeeded
  steps: 79
  final_position:
  - 0.46072183629912844
  - -0.033091561212788924
  - 0.12080247676646186
  final_orientation:
  - -0.1032905127345121
  - -0.9946512303192299
  - -1.866464707743015e-6
  - 1.6285832863457764e-8
  image_stamp_ns: 1797738240250838896
  position_error_mm: 33.172786417027176
  orientation_error_deg: 11.857369215870728
  ssim: 0.5755634917296613
  message: PSAP acquired at the last of 5 candidate(s)
  start_error:
  - 33.17644341570498
  - 41.85173928737581
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.43842931921427636
  - 0.004817888282459196
  - 0.12350022631547923
  final_orientation:
  - -0.6590642191090365
  - -0.7508213326254849
  - 0.030146039457156434
  - 0.03151028196850325
  image_stamp_ns: 1797738262215585686
  position_error_mm: 6.020307420775232
  orientation_error_deg: 8.967370369617626
  ssim: 0.29931818239447366
  message: TSP acquired at the last of 12 candidate(s)
  start_error:
  - 33.99584417336973
  - 77.43069867390169
