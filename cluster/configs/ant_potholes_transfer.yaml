# Thesis experiment 4.9: transfer from the multi-slope policy (4.8) to the multi-slope course with
# potholes, TRPO. The thesis "used the previously trained model as base, and only made the weights of output
# layer as trainable" and gave the trainable part "a combined input of both the learned representation of
# pre-trained model, and also the direct observations from the environment". Here that is:
#   transfer.freeze: [pi.net.trunk]   the policy's hidden layers keep the source run's weights bitwise
#   transfer.residual: true           the output layer becomes head([trunk(obs), obs]), initialised to
#                                     reproduce the source policy exactly (the extra columns start at 0)
#   transfer.critic: true             the value function starts from the source run too (and stays trainable:
#                                     the returns of the new course differ)
#   transfer.freeze_normalizer: null  (default) with a frozen trunk the source run's observation statistics
#                                     stay fixed, so the trunk keeps computing the same features
#
# 1. Train the source run (the 4.8 multi-slope experiment) under a fixed name:
#      climb train configs/ant_multislope_trpo.yaml --set logging.run_name=multi_slope_source
# 2. Then this one (transfer.checkpoint takes the run folder, i.e. its newest checkpoint, or one ckpt_*.pt):
#      climb train configs/ant_potholes_transfer.yaml
#      climb train configs/ant_potholes_transfer.yaml --set transfer.checkpoint=runs/<run>/checkpoints/ckpt_000120.pt
#
# Before Ray starts, climb checks that the checkpoint exists, is a TRPO run with the same observation
# (28 + n_terrain_samples) and action (8) sizes and the same hidden sizes, and that every frozen name exists.
# The network sizes and env observation options below must therefore equal the source run's.
# The thesis trained 10M steps and its agent did not get past the second (18 degree) slope.
name: ant_potholes_transfer

env:
  id: climb/AntPotholes-v0          # course multi-slope-potholes: one pothole on each slope and each flat
  kwargs:
    reward_mode: climb              # forward and upward velocity, as in 4.8
  max_episode_steps: 5000           # thesis 4.8/4.9: 5000

algo:
  name: trpo
  max_kl: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  policy_net: {hidden_sizes: [64, 64], activation: tanh}   # = configs/default.yaml (the source)
  value_net: {hidden_sizes: [64, 64], activation: tanh}
  value_epochs: 10
  value_minibatch_size: 256

exploration:
  kind: none

workers:
  num_workers: 2
  envs_per_worker: 4

train:
  total_steps: 10000000
  steps_per_iteration: 16384
  seed: 0

checkpoint:
  every: 10
  keep: 3

logging:
  logdir: runs
  video_every: 0

curriculum:
  kind: fixed
  fixed: {level: {}}

transfer:
  checkpoint: runs/multi_slope_source   # step 1's run folder; its newest checkpoint is used
  freeze: [pi.net.trunk]
  residual: true
  critic: true
  freeze_normalizer: null   # null: fixed because the trunk is frozen; false lets the statistics adapt
