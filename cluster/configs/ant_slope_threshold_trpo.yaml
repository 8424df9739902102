# The default climbing experiment until 2026-12-25 (configs/default.yaml is PPO on grooved terrain now):
# TRPO on one smooth slope whose angle a `threshold` curriculum raises from 0 (flat) towards 45 degrees as the Ant
# gets up it, rewarded for forward AND upward velocity (the thesis, sections 4.5-4.8).
#
# The course is the 8 m slope of the slope presets between two flats; every episode starts 1 m before the
# slope (start_x), so progress is made on the slope itself. The level goes up one step when the last 40
# episodes at the current level got, on average, 20% of the way to the end of the course.
# Sized for a laptop: 2 rollout workers x 4 envs (plus the learner), one TRPO update per 16384 steps.
# See README "Results" for what this budget reaches here; the full experiment is
#   climb train configs/ant_slope_threshold_trpo.yaml --set train.total_steps=10000000
# (about 80 minutes per 10M steps at the ~2000 env steps/s the 4M run made on a 2-core Xeon VM; about twice
# that on a 2-core EPYC VM at 1000-1500 steps/s). In TensorBoard: curriculum/level_mean,
# curriculum/success_rate/*, charts/max_distance, eval/max_level_climbed.
name: ant_slope_threshold_trpo

env:
  id: climb/AntSlope-v0
  kwargs:
    course: slope-9          # 3 m flat, 8 m slope, 2 m flat; the curriculum sets the slope's angle
    reward_mode: climb
  max_episode_steps: 1000

algo:
  name: trpo
  max_kl: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  policy_net: {hidden_sizes: [64, 64], activation: tanh}
  value_net: {hidden_sizes: [64, 64], activation: tanh}
  value_epochs: 10
  value_minibatch_size: 256

exploration:
  kind: none              # TRPO explores through its own Gaussian policy

workers:
  num_workers: 2
  envs_per_worker: 4
  torch_threads: 1
  cpus_per_worker: 1.0
  max_restarts: 3

train:
  total_steps: 4000000
  steps_per_iteration: 16384   # one TRPO batch: 2048 steps per env
  seed: 0
  device: cpu

checkpoint:
  every: 10
  keep: 3

logging:
  logdir: runs
  video_every: 0          # e.g. 20 for an mp4 in runs/<run>/videos every 20 iterations (needs MUJOCO_GL=egl)
  eval_every: 20          # deterministic evaluation at every level (eval/* curves) every 20 iterations
  eval_episodes: 2

curriculum:
  kind: threshold
  threshold:
    levels:
      - {slope_deg: 0.0, start_x: 2.0}
      - {slope_deg: 5.0, start_x: 2.0}
      - {slope_deg: 10.0, start_x: 2.0}
      - {slope_deg: 15.0, start_x: 2.0}
      - {slope_deg: 20.0, start_x: 2.0}
      - {slope_deg: 25.0, start_x: 2.0}
      - {slope_deg: 30.0, start_x: 2.0}
      - {slope_deg: 36.0, start_x: 2.0}
      - {slope_deg: 45.0, start_x: 2.0}
    statistic: progress
    window: 40
    promote: 0.2
