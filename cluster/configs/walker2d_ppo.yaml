# Gymnasium Walker2d-v5 with PPO at rl-baselines3-zoo's tuned Walker2d hyperparameters, 1M steps.
# The PPO-against-SB3 learning benchmark runs it (benchmarks/ppo_mujoco.py).
# Values from DLR-RM/rl-baselines3-zoo hyperparams/ppo.yml, entry Walker2d-v4 (the same numbers as its
# older Walker2d-v3 entry; the zoo has no -v5 entry; v5 keeps v4's observation, action and reward):
#   n_envs 1 x n_steps 512      -> workers 1 x 1 env, train.steps_per_iteration 512
#   batch_size 32, n_epochs 20  -> minibatch_size 32, n_epochs 20
#   gamma 0.99, gae_lambda 0.95, clip_range 0.1, learning_rate 5.05041e-05 (constant),
#   ent_coef 0.000585045, vf_coef 0.871923, max_grad_norm 1 -> the fields of the same names
#   no policy_kwargs: SB3's MlpPolicy defaults, net_arch pi [64, 64] / vf [64, 64], Tanh, ortho_init True,
#   log_std_init 0 -> policy_net / value_net 64x64 tanh with orthogonal_init (gain sqrt(2) hidden, 0.01
#   policy output, 1 value output, zero biases: SB3's gains), init_log_std 0.0
#   normalize: true (VecNormalize, obs and reward, gamma 0.99, clip 10) -> normalize_observations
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
# * Walker2d-v5 gives both feet friction 1.9 (v3/v4: right foot 0.9, left 1.9), so the zoo tuned on
#   slightly other dynamics; both sides of the benchmark run v5.
# * evaluation: ours evaluates in a background thread (logging.eval_every iterations, eval_episodes
#   deterministic episodes); the zoo evaluates every 25k steps with 5 episodes.
name: walker2d_ppo

env:
  id: Walker2d-v5
  kwargs: {}
  max_episode_steps: 1000

algo:
  name: ppo
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  learning_rate: 5.05041e-05
  lr_schedule: constant
  n_epochs: 20
  minibatch_size: 32
  ent_coef: 0.000585045
  vf_coef: 0.871923
  max_grad_norm: 1.0
  init_log_std: 0.0
  normalize_advantages: minibatch
  normalize_observations: true
  obs_clip: 10.0
  normalize_values: true
  policy_net: {hidden_sizes: [64, 64], activation: tanh, orthogonal_init: true}
  value_net: {hidden_sizes: [64, 64], activation: tanh, orthogonal_init: true}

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
