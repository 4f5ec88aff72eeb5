# The paper's experiment (Table I, Fig. 3): the Willow Garage office, the route
# (30, 10) -> (36, 42), 15 trials of DYNUS alone and of DYNUS with the high-level
# planner. "default" is the VLM when a model is configured (--model or vlm.model),
# else the offline structural scorer.
name: paper
description: >-
  Willow Garage office (3D), (30, 10) -> (36, 42): DYNUS alone vs DYNUS with the
  high-level planner, 15 trials each, as in the paper's Table I.
seed: 0
trials: 15
settings:
  # Each trial starts within 0.5 m of the route's start and senses with a little
  # range noise and dropped returns, so that trials spread as repeated Gazebo runs do.
  sim: {start_jitter_m: 0.5}
  sensor: {range_noise_m: 0.05, dropout: 0.05}
budgets: {max_sim_time_s: 600}
worlds:
  - map: willow
    pairs:
      - {name: paper-route, start: [30.0, 10.0], goal: [36.0, 42.0]}
planners:
  - dynus
  - default
