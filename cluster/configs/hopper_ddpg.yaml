# Gymnasium Hopper-v5 with DDPG (Lillicrap et al. 2016): 400x300 relu actor and critic, Gaussian action
# noise 0.1, one gradient step per env step (utd_ratio 1) as Stable-Baselines3's DDPG, 10k warm-up steps.
# DDPG is learner-bound (one 256-sample gradient step per env step): on a CPU expect hours for 1M steps;
# train.device: cuda puts the learner on a GPU when the cluster has one.
name: hopper_ddpg

env:
  id: Hopper-v5
  kwargs: {}
  max_episode_steps: 1000

algo:
  name: ddpg
  gamma: 0.99
  tau: 0.005
  actor_lr: 0.001
  critic_lr: 0.001
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 10000
  utd_ratio: 1.0
  actor_net: {hidden_sizes: [400, 300], activation: relu, orthogonal_init: false}
  critic_net: {hidden_sizes: [400, 300], activation: relu, orthogonal_init: false}

exploration:
  kind: gaussian
  gaussian:
    sigma: 0.1

workers:
  num_workers: 2
  envs_per_worker: 1

train:
  total_steps: 1000000
  steps_per_iteration: 5000    # logging / checkpoint interval of the asynchronous loop
  chunk_steps: 64
  weight_sync_every: 1
  seed: 0
  device: cpu

checkpoint:
  every: 20
  keep: 2
  save_replay_buffer: false

curriculum:
  kind: fixed
