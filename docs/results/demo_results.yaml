- view: psl
  outcome: succeeded
  steps: 26
  final_position:
  - 0.44920846858681335
  - -0.000250650228026238
  - 0.12378583240972245
  final_orientation:
  - 0.00870724825158623
  - 0.9999620911516516
  - 1.9593187301540406e-7
  - 9.352162288830076e-6
  image_stamp_ns: 1797212847787439032
  position_error_mm: 0.27875348713801434
  orientation_error_deg: 0.9977903361492416
  ssim: 0.9651213708098797
  message: PSL acquired at the last of 24 candidate(s)
- view: psap
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4633520124998107
  - -0.0004976666643615463
  - 0.12237579979725666
  final_orientation:
  - -0.008683865112295767
  - -0.9990114825772888
  - -0.0003816266860918701
  - 0.043594753428726325
  image_stamp_ns: 1797212869486900568
  position_error_mm: 3.1996306153501424
  orientation_error_deg: 5.095602853329644
  ssim: 0.8685674888998878
  message: PSAP acquired at the last of 106 candidate(s)
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.43944761542791405
  - 0.014882261257275342
  - 0.12350295398692415
  final_orientation:
  - -0.6810452102143659
  - -0.7309421619911654
  - 0.029156020334329055
  - 0.032417648681163584
  image_stamp_ns: 1797212892820564186
  position_error_mm: 1.5776780758558395
  orientation_error_deg: 6.430551846770356
  ssim: 0.4651889171206903
  message: TSP acquired at the last of 37 candidate(s)
