# The headline experiment's curriculum arm: TRPO on the grooved slope (the thesis' footholds, section 4.8),
# every env on its own slope (`terrain_levels`, legged_gym's terrain curriculum). An env goes one level
# steeper after an episode that got half of the way up the course on the gentle slopes (0-15 degrees) and
# 0.85 of it from 20 degrees up, i.e. over the top edge (at about 0.8 of the course) onto the plateau: the
# third 10M run, promoting at 0.5 everywhere, climbed the whole 30 degree slope and stalled at the lip, which
# no env had practised; promoting at 0.85 from its 7.86M checkpoint (branch c) first crossed the top of 20
# and 25 degrees. A rung at 33 degrees with 0.2 m deep grooves sits between 30 (0.2 x 0.1 m notches) and 36
# (the preset's footholds: 0.3 m deep x 0.2 m wide; until 2026-12-24 0.3 x 0.3 m, on which the first
# four 10M runs stopped).
# One that fell short of 15% goes one level easier, and an env past 45 degrees goes back to a random slope
# so that the easier ones are not forgotten. An episode ends when the Ant has not made 0.1 m of progress
# for 100 steps (5 s; `stall_steps`), so that standing still at the foot of the slope does not pay (what
# the first 10M run, without it, learned). The policy starts with a standard deviation of 0.37
# (init_log_std -1): at 1.0 the flailing Ant ended its episodes within 20-35 steps and took 3M steps to make
# them longer (the second 10M run). The goal: the deterministic policy reaches the top of 36 degrees (and 45,
# which the thesis never reached) within 10M env steps. The arms to compare it with, same budget and seed:
#   climb train configs/ant_grooved_curriculum.yaml --set curriculum.kind=fixed \
#       --set curriculum.fixed.level="{slope_deg: 36.0, start_x: 2.0}"           # no curriculum
#   climb train configs/ant_multislope_trpo.yaml --set train.total_steps=10000000  # the thesis' course
# The third 10M run: --set curriculum.terrain_levels.promote_progress=0.5 and no 33 degree rung (its
# levels: benchmarks/results/grooved_headline/curriculum_std037/config.until-20261223-220651.yaml); the
# second: that, and --set algo.init_log_std=0.0; the first: that, and --set env.kwargs.stall_steps=0
#   --set curriculum.terrain_levels.promote_progress=0.3 --set curriculum.terrain_levels.demote_progress=0.1
# Every episode starts 1 m before the slope (start_x). Eval: each level, eval/max_level_climbed.
name: ant_grooved_curriculum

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
      - {slope_deg: 20.0, start_x: 2.0}
      - {slope_deg: 25.0, start_x: 2.0}
      - {slope_deg: 30.0, start_x: 2.0}
      - {slope_deg: 33.0, start_x: 2.0, groove_depth: 0.2}
      - {slope_deg: 36.0, start_x: 2.0}
      - {slope_deg: 40.0, start_x: 2.0}
      - {slope_deg: 45.0, start_x: 2.0}
    #                 0    5    10   15   20    25    30    33    36    40    45 degrees
    promote_progress: [0.5, 0.5, 0.5, 0.5, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85]
    demote_progress: 0.15
    initial_levels: 2
