# Gymnasium Hopper-v5 with PPO at rl-baselines3-zoo's tuned Hopper hyperparameters, 1M steps.
# The PPO-against-SB3 learning benchmark runs it (benchmarks/ppo_mujoco.py).
# Values from DLR-RM/rl-baselines3-zoo hyperparams/ppo.yml, entry Hopper-v4 (the same numbers as its
# older Hopper-v3 entry; the zoo has no -v5 entry, and v5 keeps v4's observation, action and reward):
#   n_envs 1 x n_steps 512      -> workers 1 x 1 env, train.steps_per_iteration 512
#   batch_size 32, n_epochs 5   -> minibatch_size 32, n_epochs 5
#   gamma 0.999, gae_lambda 0.99, clip_range 0.2, learning_rate 9.80828e-05 (constant),
#   ent_coef 0.00229519, vf_coef 0.835671, max_grad_norm 0.7 -> the fields of the same names
#   policy_kwargs: net_arch pi [256, 256] / vf [256, 256], activation_fn ReLU, log_std_init -2,
#   ortho_init False -> policy_net / value_net 256x256 relu with orthogonal_init false (PyTorch's
#   default init, as SB3 without ortho_init), init_log_std -2.0
#   normalize: true (VecNormalize, obs and reward, gamma 0.999, clip 10) -> normalize_observations
#   (running mean/std, clip obs_clip 10)
# SB3 defaults the zoo leaves alone and ours equal: Adam eps 1e-5, advantages standardized per minibatch,
# no value clipping (clip_range_vf None -> 0), no target_kl, state-independent log-std, actions clipped to
# the box, bootstrap at time-limit truncation.
# Differences that remain:
# * reward normalization: VecNormalize divides each reward by the running std of the discounted return
#   (clipped to +-10). Ours has no reward scaling; its counterpart is normalize_values (value targets
#   standardized by the running mean/std of the GAE returns). The policy loss is the same either way
#   (advantages are standardized per minibatch); the value loss's scale, and so its share of the clipped
#   gradient norm, differs.
# * observation statistics: VecNormalize updates them at every env step; ours once per update, from the
#   batch just used, so a rollout is collected with fixed statistics (needed for exact old log-probs).
# * evaluation: ours evaluates in a background thread (logging.eval_every iterations, eval_episodes
#   deterministic episodes); the zoo evaluates every 25k steps with 5 episodes.
name: hopper_ppo

env:
  id: Hopper-v5
  kwargs: {}
  max_episode_steps: 1000

algo:
  name: ppo
  gamma: 0.999
  gae_lambda: 0.99
  clip_range: 0.2
  learning_rate: 9.80828e-05
  lr_schedule: constant
  n_epochs: 5
  minibatch_size: 32
  ent_coef: 0.00229519
  vf_coef: 0.835671
  max_grad_norm: 0.7
  init_log_std: -2.0
  normalize_advantages: minibatch
  normalize_observations: true
  obs_clip: 10.0
  normalize_values: true
  policy_net: {hidden_sizes: [256, 256], activation: relu, orthogonal_init: false}
  value_net: {hidden_sizes: [256, 256], activation: relu, orthogonal_init: false}

exploration:
  kind: none

workers:
  num_workers: 1
  envs_per_worker: 1

train:
  total_steps: 1000000
  steps_per_iteration: 512
  seed: 0

checkpoint:
  every: 100
  keep: 2

logging:
  eval_every: 50        # 25600 steps, about the zoo's 25000
  eval_episodes: 5

curriculum:
  kind: fixed
