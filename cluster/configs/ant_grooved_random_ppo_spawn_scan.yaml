# Run 11's recipe (configs/ant_grooved_random_ppo_spawn.yaml: PPO, terrain drawn per episode, starts drawn
# along the slope above the flat rung) with a height scan at the grooves' scale. Every earlier run saw the
# terrain at 5 points 0.5 m apart from 0.5 m to 2.5 m ahead of the torso: grooves 0.15-0.25 m wide and
# 0.4-0.7 m apart fall between those points, and nothing under the feet or behind them is seen at all (the
# Ant's feet reach about 0.8 m from its torso). Here 25 heights 0.1 m apart from 0.8 m behind the torso to
# 1.6 m ahead, as legged robots' height scans (legged_gym: a 0.1 m grid around the base) see the ground their
# feet land on. The observation has 53 entries (run 11: 33), so nothing transfers from the earlier runs.
# Run 13 of the ledger (benchmarks/results/grooved_headline/README.md): at 10M steps with the 64-64 policy it
# learned slower than run 11 and its final policy is worse on every slope.
name: ant_grooved_random_ppo_spawn_scan

env:
  id: climb/AntGroovedSlope-v0
  kwargs:
    course: grooved-18      # 3 m flat, 8 m grooved slope, 2 m flat; the curriculum sets the angle
    reward_mode: climb
    stall_steps: 100        # 0.1 m of progress (stall_distance) within 100 steps, or the episode ends
    n_terrain_samples: 25   # a height scan from 0.8 m behind the torso to 1.6 m ahead of it, 0.1 m apart
    terrain_sample_spacing: 0.1
    terrain_sample_start: -0.8
  max_episode_steps: 1000

algo:
  name: ppo
  init_log_std: -1.0      # policy std 0.37 at the start, as the TRPO runs
  policy_net: {hidden_sizes: [64, 64], activation: tanh}
  value_net: {hidden_sizes: [64, 64], activation: tanh}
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
