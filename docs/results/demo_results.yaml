- view: psl
  outcome: succeeded
  steps: 32
  final_position:
  - 0.449169012393992
  - -0.0002499136639796348
  - 0.12378965462761471
  final_orientation:
  - 1.278503995273151e-8
  - -0.9999999999721646
  - -7.07736744167255e-8
  - 7.460949490698864e-6
  image_stamp_ns: 1797604828189585770
  position_error_mm: 0.2631348833365355
  orientation_error_deg: 0.0008550004912886274
  ssim: 0.9745130704263163
  message: PSL acquired at the last of 32 candidate(s)
- view: psap
  outcome: succeeded
  steps: 120
  final_position:
  - 0.46503386739795755
  - -0.007127620740184012
  - 0.12210643713078077
  final_orientation:
  - 0.1724570173101387
  - -0.9763469893575277
  - -0.018901679432872794
  - 0.12902658666956643
  image_stamp_ns: 1797604850722849795
  position_error_mm: 8.628934358952451
  orientation_error_deg: 24.97299366341705
  ssim: 0.4853455485263699
  message: PSAP acquired at the last of 44 candidate(s)
- view: tsp
  outcome: succeeded
  steps: 120
  final_position:
  - 0.4427837566997702
  - 0.011519343300984038
  - 0.12360132749604458
  final_orientation:
  - -0.7093935085489163
  - -0.7043237050266599
  - -0.015696163852545145
  - 0.021038037134947073
  image_stamp_ns: 1797604872289844398
  position_error_mm: 4.248745463505204
  orientation_error_deg: 3.0361017135734896
  ssim: 0.6130569938834195
  message: TSP acquired at the last of 33 candidate(s)
