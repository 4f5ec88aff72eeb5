# Every start of the DYNUS repository's launch and benchmark files in the Willow
# Garage office (data/maps/willow_garage_office3d/README.md) to its one goal.
name: willow-routes
description: >-
  Willow Garage office (3D): the five DYNUS starts to the goal (36, 42), DYNUS alone,
  the default scorer, greedy frontier and the oracle.
seed: 0
trials: 3
settings:
  sim: {start_jitter_m: 0.5}
  sensor: {range_noise_m: 0.05, dropout: 0.05}
budgets: {max_sim_time_s: 900}
worlds:
  - map: willow
    pairs:
      - {name: paper-route, start: [30.0, 10.0], goal: [36.0, 42.0]}
      - {name: benchmark-route-2, start: [13.0, 2.5], goal: [36.0, 42.0]}
      - {name: benchmark-route-1, start: [8.0, 2.0], goal: [36.0, 42.0]}
      - {name: run-single-sim, start: [8.0, 1.0], goal: [36.0, 42.0]}
      - {name: docker-sim, start: [8.0, 0.0], goal: [36.0, 42.0]}
planners:
  - dynus
  - default
  - greedy-frontier
  - oracle
