name: ant_grooved_random_ppo_spawn
env:
  id: climb/AntGroovedSlope-v0
  kwargs:
    course: grooved-18
    reward_mode: climb
    stall_steps: 100
  max_episode_steps: 1000
algo:
  name: ppo
  policy_net:
    hidden_sizes:
    - 64
    - 64
    activation: tanh
    orthogonal_init: true
  value_net:
    hidden_sizes:
    - 64
    - 64
    activation: tanh
    orthogonal_init: true
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: 0.0
  learning_rate: 0.0003
  lr_schedule: adaptive
  lr_decay_steps: 0
  desired_kl: 0.01
  n_epochs: 5
  minibatch_size: 2048
  ent_coef: 0.0
  vf_coef: 1.0
  max_grad_norm: 1.0
  target_kl: 0.0
  adam_eps: 1.0e-05
  init_log_std: -1.0
  normalize_advantages: minibatch
  normalize_observations: true
  obs_clip: 10.0
  normalize_values: true
exploration:
  kind: none
  warmup_steps: 0
  gaussian:
    sigma: 0.1
  ou:
    theta: 0.15
    sigma: 0.2
    dt: 0.01
  polyrl:
    bond_length: 0.1
    persistence_length: 1.0
    sigma: 0.05
    compensate_sigma: false
    epsilon: 0.9
    min_check_states: 10
    on_exit: policy
    start: policy
    start_prob: 1.0
    restart_prob: 0.05
    restart_decay: 0.999
    restart_min: 0.0
    max_chain_length: 0
workers:
  num_workers: 2
  envs_per_worker: 4
  torch_threads: 1
  cpus_per_worker: 0.5
  max_restarts: 3
  recovery_timeout_s: 30.0
  placement: spread
  resources: {}
train:
  total_steps: 1500000
  steps_per_iteration: 8192
  seed: 3
  chunk_steps: 64
  weight_sync_every: 1
  device: cpu
  learner_threads: 1
checkpoint:
  every: 10
  every_minutes: 10.0
  keep: 3
  save_replay_buffer: false
logging:
  logdir: runs/pbt_climb
  run_name: seed=3
  video_every: 0
  video_steps: 500
  eval_every: 40
  eval_episodes: 2
curriculum:
  kind: terrain_levels
  value_key: slope_deg
  fixed:
    level: {}
  threshold:
    levels:
    - slope_deg: 0.0
    - slope_deg: 9.0
    - slope_deg: 18.0
    - slope_deg: 27.0
    - slope_deg: 36.0
    - slope_deg: 45.0
    statistic: progress
    window: 50
    promote: 0.5
    demote: null
  terrain_levels:
    levels:
    - slope_deg: 0.0
      start_x: 2.0
      groove_depth:
      - 0.1
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 10.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.1
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 20.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.1
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 25.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.1
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 30.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.1
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 33.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.2
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 36.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.2
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 40.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.2
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    - slope_deg: 45.0
      start_x:
      - 2.0
      - 10.5
      groove_depth:
      - 0.2
      - 0.3
      groove_width:
      - 0.15
      - 0.25
      groove_spacing:
      - 0.4
      - 0.7
      friction:
      - 1.0
      - 1.5
    promote_progress:
    - 0.5
    - 0.5
    - 0.85
    - 0.85
    - 0.85
    - 0.85
    - 0.85
    - 0.85
    - 0.85
    demote_progress: 0.15
    initial_levels: 2
    replay_fraction: 0.2
    replay_first_fraction: 0.0
  schedule:
    steps:
    - 0
    levels:
    - {}
    interpolate: false
  learning_progress:
    ranges:
      slope_deg:
      - 0.0
      - 45.0
    base: {}
    statistic: progress
    fit_every: 50
    history: 1000
    random_fraction: 0.2
    max_components: 5
transfer:
  checkpoint: null
  freeze: []
  residual: false
  critic: true
  freeze_normalizer: null
