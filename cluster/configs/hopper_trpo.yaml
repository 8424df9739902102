# Gymnasium Hopper-v5 with TRPO (thesis experiment 4.1 used Hopper-v2 as the warm-up task).
# Batch and network as sb3-contrib's TRPO defaults (2048 steps per update, 64x64 tanh), so the
# end-to-end benchmark compares like with like. 1M env steps.
name: hopper_trpo

env:
  id: Hopper-v5
  kwargs: {}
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
  num_workers: 2
  envs_per_worker: 1

train:
  total_steps: 1000000
  steps_per_iteration: 2048
  seed: 0

checkpoint:
  every: 50
  keep: 3

curriculum:
  kind: fixed
