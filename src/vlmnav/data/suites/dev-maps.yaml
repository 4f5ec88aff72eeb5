# The 17 real buildings bundled in data/maps/dev, with start/goal pairs sampled
# so that the straight line between them crosses walls (detour ratio >= 1.3)
# and they lie at least 10 m apart through free space (the smallest house is 19 x 12 m).
name: dev-maps
description: >-
  17 real buildings (offices, hospitals, a hotel, university floors, houses): sampled
  pairs whose straight line crosses walls; DYNUS alone, the default scorer, greedy
  frontier and the oracle.
seed: 0
trials: 1
sample: {count: 3, seed: 0, min_geodesic_m: 10.0, min_detour_ratio: 1.3}
budgets: {max_sim_time_s: 900}
worlds:
  - kth_50010535_PLAN1
  - kth_50052748
  - kth_50052751
  - willow_garage
  - aws_hospital
  - aws_small_house
  - braincorp_vw_ground_truth
  - rmf_clinic_L1
  - rmf_hotel_L1
  - houseexpo_1eb932a2
  - houseexpo_20ec9ec7
  - houseexpo_2b2708ca
  - houseexpo_4244ce90
  - houseexpo_4e7034e3
  - houseexpo_5c4be780
  - houseexpo_68a29567
  - houseexpo_76d71987
planners:
  - dynus
  - default
  - greedy-frontier
  - oracle
