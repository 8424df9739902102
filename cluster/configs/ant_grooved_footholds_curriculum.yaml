# The headline experiment with a ladder that grows the grooves to the target's footholds before it raises
# the slope: TRPO on the grooved slope, every env on its own level (`terrain_levels`), as in
# ant_grooved_curriculum.yaml, but at 15 degrees the grooves deepen from the presets' 0.1 x 0.2 m notches to
# 0.3 m deep x 0.2 m wide, widen to 0.25 and then to the 0.3 x 0.3 m footholds (every 0.5 m) that the 36 and
# 45 degree presets had until 2026-12-24 (now 0.3 x 0.2 m), and every steeper rung keeps those footholds.
# Why: the fourth 10M run of ant_grooved_curriculum.yaml, whose ladder keeps the notches below 36 degrees,
# stopped at 1-3 m on 36; its final policy on a grid of slope x groove geometry
# (benchmarks/results/grooved_headline/level_grid_lip.md) stops at 1.2-1.8 m on 0.3 x 0.3 m grooves at
# every slope, the flat included, while it climbs on 0.3 m deep x 0.2 m wide ones (9.3 m at 20 degrees)
# and on 0.1 m deep x 0.3 m wide ones: a groove both deep and wide traps a leg. With the footholds on every
# rung from the flat (the first version of this file) no env left the flat in 1.6M steps
# (benchmarks/results/grooved_headline/footholds_flat/). Promotion, demotion, the stall rule and the
# initial std are ant_grooved_curriculum.yaml's; the 15 degree groove rungs promote at half the course.
#   climb train configs/ant_grooved_footholds_curriculum.yaml --no-progress
name: ant_grooved_footholds_curriculum
env:
  id: climb/AntGroovedSlope-v0
  kwargs:
    course: grooved-18      # 3 m flat, 8 m grooved slope, 2 m flat; the curriculum sets the angle
    reward_mode: climb
    stall_steps: 100        # 0.1 m of progress (stall_distance) within 100 steps, or the episode ends
  max_episode_steps: 1000

algo:
  name: trpo
  max_kl: 0.01
  init_log_std: -1.0      # policy std 0.37 at the start (the TRPO default, 0.0, is std 1)
  policy_net: {hidden_sizes: [64, 64], activation: tanh}
  value_net: {hidden_sizes: [64, 64], activation: tanh}
  value_minibatch_size: 256

workers:
  num_workers: 2
  envs_per_worker: 4

train:
  total_steps: 10000000
  steps_per_iteration: 16384
  seed: 0

checkpoint:
  every: 20
  keep: 3

logging:
  eval_every: 20
  eval_episodes: 2

curriculum:
  kind: terrain_levels
  terrain_levels:
    levels:
      - {slope_deg: 0.0, start_x: 2.0}
      - {slope_deg: 5.0, start_x: 2.0}
      - {slope_deg: 10.0, start_x: 2.0}
      - {slope_deg: 15.0, start_x: 2.0}
      - {slope_deg: 15.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.2}
      - {slope_deg: 15.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.25}
      - {slope_deg: 15.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
      - {slope_deg: 20.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
      - {slope_deg: 25.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
      - {slope_deg: 30.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
      - {slope_deg: 33.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
      - {slope_deg: 36.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
      - {slope_deg: 40.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
      - {slope_deg: 45.0, start_x: 2.0, groove_depth: 0.3, groove_width: 0.3}
    # degrees:         0    5    10   15  15/.2 15/.25 15/.3  20    25    30    33    36    40    45
    promote_progress: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5,  0.5,  0.85, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85]
    demote_progress: 0.15
    initial_levels: 2
