# SAC hyperparameters keyed by environment id (rl-zoo layout); see ppo.yml for the keys, the
# decision rate (ActionRepeat), the discount and the episode end, which SAC shares.
#
# Where the values come from (rl-baselines3-zoo hyperparams/sac.yml, its pybullet defaults, and
# the search on training seeds, agents/configs/search/sac_*.md):
# - learning rate 7.3e-4, tau 0.02, learning_starts 10,000, batch 256, buffer 300,000, automatic
#   entropy weight, gSDE with log_std_init -3: rl-zoo's pybullet entries.
# - The search (agents/configs/search/sac_*.md, before the reward floor): no variant learned the
#   retrieval in 60k decisions. All settled on paying the tether out, which ends the episode
#   within ~8 decisions at a cost of 130-140 (holding the tension costs 61): automatic or fixed
#   entropy weight, with or without gSDE, random or policy warm-up.
# - reward_floor -100 (-1,000 on the F-15) and the checkpoint selection: as in ppo.yml.
# - gamma 0.99 rather than rl-zoo's 0.98: the horizon matched to the 126-decision episode.
# - Update-to-data ratio 1/4 (4 environments, one gradient step per vector step) and [64, 64]
#   networks instead of rl-zoo's 1 and [400, 300]: one gradient step of [400, 300] costs 38 ms on
#   one core of this machine (64x64: 15 ms), so rl-zoo's recipe would take 1 h per 100k decisions.
#   The tethers' entries take SB3's default [256, 256], which the rigid tether's search found
#   worth twice the wall time.
#   With the floor, the search on seed 100 bought little with three times the gradient steps:
#   120k decisions at this ratio plateau at 22-24 on the tuning seeds from 50k on
#   (budget_120k), a ratio of 1 over the 40k decisions ends at 25.6 (update_to_data_1).
tether_env/RigidTetherRetrieval-v0:
  # SB3's state-dependent Gaussian noise instead of gSDE from log std -3 (the wider exploration
  # PPO needed): search variants independent_noise_120k (17.4 on the tuning seeds of seed 100
  # at 120k decisions, where gSDE at the same budget plateaued at 22) and
  # independent_noise_400k (14.1 at best, at 140k decisions, 15-18 from there to 240k, where it
  # was stopped); hence 150k decisions. SB3's default network, 256 x 256 (search variant
  # independent_noise_150k_256_256): below the 64 x 64 run at 12 of the 13 evaluations from
  # 30k decisions on, 13.2 at best against 14.1, at about twice the wall time (12-13 min per
  # run); 3-step returns, a falling learning rate and a lower entropy target did worse.
  n_timesteps: 150000
  n_envs: 4
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
    - agents.wrappers.ActionRepeat: {repeat: 10}
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  reward_floor: -100.0
  learning_rate: 0.00073
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: {net_arch: [256, 256]}

tether_env/FlexibleTetherRetrieval-v0:
  # The rigid tether's entry (same task, starts and decision horizon), without a search of
  # its own.
  n_timesteps: 150000
  n_envs: 4
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
    - agents.wrappers.ActionRepeat: {repeat: 10}
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  reward_floor: -100.0
  learning_rate: 0.00073
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: {net_arch: [256, 256]}

tether_env/F15Fault-v0:
  # Two stages. The first (hard_over/sac.yml: the hard-over alone, 600k decisions) flew the
  # hard-over in every benchmark episode but lost the aircraft after the lock and the loss of
  # effectiveness, faults it never saw, in 12 of 15. The second, this entry: every benchmark
  # fault, one drawn per episode (scenario any_fault), for 200k more decisions from each seed's
  # hard-over agent (init_from: its selected checkpoint, its normalisation, the replay buffer
  # of its last checkpoint), with the first stage's hyperparameters. The training cost reported
  # includes the first stage. Measured: the five keep control in all 225 benchmark episodes of
  # the three faults, at 12 times the LQR's cost after the hard-over; their curves are flat
  # over the 200k decisions.
  n_timesteps: 200000
  init_from: agents/pretrained/hard_over/sac/tether_env_F15Fault-v0/seed{seed}
  n_envs: 4
  policy: MlpPolicy
  scenario: any_fault
  env_kwargs:
    observation: state
  wrappers:
    - controllers.f15.PrivilegedObservation
    - agents.wrappers.ActionRepeat: {repeat: 5}
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: trim}
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 0.00073
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  use_sde: true
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1}
