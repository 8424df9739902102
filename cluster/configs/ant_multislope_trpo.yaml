# Thesis experiment 4.8: the Ant on the multi-slope course (grooved slopes of 9, 18, 27, 36 and 45 degrees with
# flats between: the curriculum is built into the course), rewarded for forward AND upward velocity, TRPO.
# It was the default experiment until the threshold curriculum of configs/default.yaml replaced it.
#
# Measured (run `default_session1`, 2026-12-14, quiet 2-core Xeon VM, 2 workers x 4 envs): 2.0M steps in 999 s
# (~2000 env steps/s); mean episodic return rose from -37 to +29 and the mean max distance from 0.5 m to 1.8 m,
# with episodes of ~28 steps: the Ant learns short lunges and has not reached the first slope (3 m ahead of the
# spawn) by 2M steps (`climb eval` of that run, 5 deterministic episodes: max distance 2.39 m, best 3.52 m).
# The thesis trained 10M steps: --set train.total_steps=10000000. It is also the source run of
# configs/ant_potholes_transfer.yaml (thesis 4.9).
name: ant_multislope_trpo

env:
  id: climb/AntClimb-v0
  kwargs:
    course: multi-slope
    reward_mode: climb
  max_episode_steps: 5000   # thesis 4.8 (250 s of simulated time; the course is ~45 m long)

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
  total_steps: 2000000
  steps_per_iteration: 16384   # one TRPO batch: 2048 steps per env
  seed: 0
  device: cpu

checkpoint:
  every: 10
  keep: 3

logging:
  logdir: runs
  video_every: 0          # e.g. 20 for an mp4 in runs/<run>/videos every 20 iterations (needs MUJOCO_GL=egl)
  eval_every: 10          # deterministic evaluation (eval/* curves) every 10 iterations
  eval_episodes: 5

curriculum:
  kind: fixed
  fixed: {level: {}}      # the course comes from env.kwargs
