# Thesis experiment 4.6: the Ant on a single 9 degree slope, TRPO, reward for forward and
# upward velocity, episode ends at the top or when the torso touches anything. The thesis trained 10M
# env steps (78 hours then); here 4 workers x 4 envs (5 cores busy). Measured (run slope9_s4, 2026-12-15,
# 2-core VM, --set workers.num_workers=2): 6M steps in 45 minutes; the stochastic policy reached the end
# of the course in 64% of its episodes, the deterministic one stood on the top of the slope (README).
name: ant_slope9_trpo

env:
  id: climb/AntSlope-v0
  kwargs:
    slope_deg: 9.0
    reward_mode: climb
  max_episode_steps: 1000

algo:
  name: trpo
  max_kl: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  policy_net: {hidden_sizes: [64, 64], activation: tanh}
  value_net: {hidden_sizes: [64, 64], activation: tanh}

exploration:
  kind: none

workers:
  num_workers: 4
  envs_per_worker: 4

train:
  total_steps: 10000000
  steps_per_iteration: 16384   # 1024 steps per env
  seed: 0

checkpoint:
  every: 20
  keep: 3

logging:
  logdir: runs
  video_every: 100
  eval_every: 10          # deterministic evaluation (eval/* curves) every 10 iterations
  eval_episodes: 5

curriculum:
  kind: fixed
  fixed: {level: {slope_deg: 9.0}}   # also what curriculum/level_mean shows in TensorBoard
