# Seeded procedural offices (corridors, dead-end side rooms, rooms with two doors,
# loops): buildings no scorer was tuned on.
name: procedural
description: >-
  Ten procedural offices, two sampled pairs each whose straight line crosses walls;
  DYNUS alone, the default scorer, greedy frontier and the oracle.
seed: 0
trials: 1
sample: {count: 2, seed: 0, min_geodesic_m: 15.0, min_detour_ratio: 1.3}
budgets: {max_sim_time_s: 900}
worlds:
  - {procedural: {seed: 1}}
  - {procedural: {seed: 2}}
  - {procedural: {seed: 3}}
  - {procedural: {seed: 4}}
  - {procedural: {seed: 5}}
  - {procedural: {seed: 6}}
  - {procedural: {seed: 7}}
  - {procedural: {seed: 8}}
  - {procedural: {seed: 9}}
  - {procedural: {seed: 10}}
planners:
  - dynus
  - default
  - greedy-frontier
  - oracle
