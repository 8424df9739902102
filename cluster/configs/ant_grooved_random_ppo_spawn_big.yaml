# Run 11's recipe (configs/ant_grooved_random_ppo_spawn.yaml: PPO, terrain drawn per episode, starts drawn
# along the slope above the flat rung) with the policy and value networks legged_gym trains its rough-terrain
# robots with through rsl_rl: 512-256-128 ELU, where every earlier run had 64-64 tanh. Across runs 10-13 each
# recipe gained one slope and lost another at 10M steps (run 11: 20 degrees 5/5, flat 3/5; run 12: flat and
# 10 5/5, 20 0/5): the small policy seems to hold one or two slopes' gaits at a time.
# Run 14 of the ledger (benchmarks/results/grooved_headline/README.md).
name: ant_grooved_random_ppo_spawn_big

env:
  id: climb/AntGroovedSlope-v0
  kwargs:
    course: grooved-18      # 3 m flat, 8 m grooved slope, 2 m flat; the curriculum sets the angle
    reward_mode: climb
    stall_steps: 100        # 0.1 m of progress (stall_distance) within 100 steps, or the episode ends
  max_episode_steps: 1000

algo:
  name: ppo
  init_log_std: -1.0      # policy std 0.37 at the start, as the TRPO runs
  policy_net: {hidden_sizes: [512, 256, 128], activation: elu}   # rsl_rl / legged_gym rough-terrain sizes
  value_net: {hidden_sizes: [512, 256, 128], activation: elu}
  n_epochs: 5
  minibatch_size: 2048
  learning_rate: 0.0003
  lr_schedule: adaptive
  desired_kl: 0.01
  clip_range: 0.2
  vf_coef: 1.0
  max_grad_norm: 1.0
  ent_coef: 0.0

workers:
  num_workers: 2
  envs_per_worker: 4

train:
  total_steps: 10000000
  steps_per_iteration: 8192
  learner_threads: 2       # the workers wait while PPO's epochs run: the update may use both cores
  seed: 0

checkpoint:
  every: 40
  keep: 3

logging:
  eval_every: 40
  eval_episodes: 2

curriculum:
  kind: terrain_levels
  terrain_levels:
    levels:
      - {slope_deg: 0.0, start_x: 2.0, groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 10.0, start_x: [2.0, 10.5], groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 20.0, start_x: [2.0, 10.5], groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 25.0, start_x: [2.0, 10.5], groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 30.0, start_x: [2.0, 10.5], groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 33.0, start_x: [2.0, 10.5], groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 36.0, start_x: [2.0, 10.5], groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 40.0, start_x: [2.0, 10.5], groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 45.0, start_x: [2.0, 10.5], groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
    #                 0    10   20    25    30    33    36    40    45 degrees
    promote_progress: [0.5, 0.5, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85]
    demote_progress: 0.15
    initial_levels: 2
    replay_fraction: 0.2
