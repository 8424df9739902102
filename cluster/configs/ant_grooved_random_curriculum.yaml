# The headline climb with the terrain randomized within each level (the climbing issue's first lever) and
# the solved levels kept in play: legged_gym randomizes friction and terrain per episode so that the policy
# learns climbing rather than one course; the 18.2M-step policy of the seventh headline run climbs the
# grooved-30 preset to the top 4 times in 5 yet stops within 3 m on a longer 30 degree slope with other
# grooves, and has forgotten 20 degrees. Against the seventh run (its rungs: 0, 10, 20, 25, ... 45):
# * every rung draws, at every reset, its grooves' depth, width and spacing and the terrain's friction from
#   ranges (the env's `[low, high]` level options): depth 0.1-0.3 m (0.2-0.3 from 36 degrees, the
#   footholds' rule: 0.1 m grooves hold no Ant there), width 0.15-0.25 m, spacing 0.4-0.7 m, friction 1.0-1.5;
# * replay_fraction 0.2: about a sixth of an env's iterations at a random easier rung, against forgetting;
# * 8192 steps per iteration (was 16384): twice the policy updates in the same 10M steps.
# The seventh run's promote/demote rule, stall rule, policy and value nets and trust region are unchanged.
name: ant_grooved_random_curriculum

env:
  id: climb/AntGroovedSlope-v0
  kwargs:
    course: grooved-18      # 3 m flat, 8 m grooved slope, 2 m flat; the curriculum sets the angle
    reward_mode: climb
    stall_steps: 100        # 0.1 m of progress (stall_distance) within 100 steps, or the episode ends
  max_episode_steps: 1000

algo:
  name: trpo
  max_kl: 0.01
  init_log_std: -1.0      # policy std 0.37 at the start (the TRPO default, 0.0, is std 1)
  policy_net: {hidden_sizes: [64, 64], activation: tanh}
  value_net: {hidden_sizes: [64, 64], activation: tanh}
  value_minibatch_size: 256

workers:
  num_workers: 2
  envs_per_worker: 4

train:
  total_steps: 10000000
  steps_per_iteration: 8192
  seed: 0

checkpoint:
  every: 40
  keep: 3

logging:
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
      - {slope_deg: 30.0, start_x: 2.0, groove_depth: [0.1, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 33.0, start_x: 2.0, groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 36.0, start_x: 2.0, groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 40.0, start_x: 2.0, groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
      - {slope_deg: 45.0, start_x: 2.0, groove_depth: [0.2, 0.3], groove_width: [0.15, 0.25], groove_spacing: [0.4, 0.7], friction: [1.0, 1.5]}
    #                 0    10   20    25    30    33    36    40    45 degrees
    promote_progress: [0.5, 0.5, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85]
    demote_progress: 0.15
    initial_levels: 2
    replay_fraction: 0.2
