# The default climbing experiment (what `make train` / the README's `climb train configs/default.yaml` runs):
# PPO up a grooved slope whose angle a `terrain_levels` curriculum raises from flat to 25 degrees, every
# episode on terrain drawn at random within its level (groove depth, width and spacing, friction), rewarded
# for forward and upward velocity (the thesis, sections 4.5-4.8).
#
# It is the headline recipe (configs/ant_grooved_random_ppo.yaml: PPO climbed the curriculum twice as fast
# as any TRPO run there) cut to a budget that finishes within about an hour on a 2-core machine: 6M steps and
# the rungs up to 25 degrees, so the last hour's policy is trained on the slopes it is judged on.
#   - the course: 3 m flat, an 8 m grooved slope, 2 m flat; every episode starts 1 m before the slope
#     (start_x); an episode ends when the Ant makes less than 0.1 m of progress in 100 steps (stall_steps);
#   - the curriculum: every env has its own level; it goes up a rung when its episodes there reach 50%
#     (0 and 10 degrees) or 85% of the way to the top on average, down when they stay below 15%; a fifth of
#     the resets replay a rung below the env's own, so the solved slopes stay in play;
#   - PPO as rsl_rl / legged_gym update with it: 5 epochs of 4 minibatches of each 8192-step batch, the
#     learning rate adapted to a KL of 0.01, clip 0.2, policy std 0.37 at the start;
#   - 2 rollout workers x 4 envs plus the learner; an evaluation of every rung every 40 iterations
#     (eval/max_level_climbed), and the final policy's at the end (the run's last lines say what it climbed).
# What it reaches here: README "Results". The headline curriculum to 45 degrees: configs/ant_grooved_random_ppo.yaml.
name: default_climb_ppo

env:
  id: climb/AntGroovedSlope-v0
  kwargs:
    course: grooved-18      # the curriculum sets the angle and draws the grooves and friction
    reward_mode: climb
    stall_steps: 100
  max_episode_steps: 1000

algo:
  name: ppo
  init_log_std: -1.0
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

exploration:
  kind: none              # PPO explores through its own Gaussian policy

workers:
  num_workers: 2
  envs_per_worker: 4
  torch_threads: 1
  cpus_per_worker: 1.0
  max_restarts: 3

train:
  total_steps: 6000000
  steps_per_iteration: 8192
  seed: 0
  device: cpu

checkpoint:
  every: 40
  keep: 3

logging:
  logdir: runs
  video_every: 0          # e.g. 40 for an mp4 in runs/<run>/videos every 40 iterations (needs MUJOCO_GL=egl)
  eval_every: 40
  eval_episodes: 2

curriculum:
  kind: terrain_levels
  terrain_levels:
    levels:
      - {slope_deg: 0.0, start_x: 2.0, groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 10.0, start_x: 2.0, groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 20.0, start_x: 2.0, groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 25.0, start_x: 2.0, groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
    #                 0    10   20    25 degrees
    promote_progress: [0.5, 0.5, 0.85, 0.85]
    demote_progress: 0.15
    initial_levels: 2
    replay_fraction: 0.2
