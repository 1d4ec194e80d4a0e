# The SAC configs as shipped until the rigid tether's entry took SB3's independent Gaussian noise
# and 150k decisions (search variants independent_noise_120k and _400k; agents/configs/sac.yml
# is the shipped file): the base of the rigid tether's and the F-15's SAC search variants in
# agents/configs/search.yml, kept so that each variant's listed changes still mean what they
# meant when it ran. Its F-15 entry is the one shipped until that entry took 600k decisions
# and the search variant no_floor_norm_reward_gsde_-1_100k. The comments below are those of
# that time.
#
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
#   With the floor, the search on seed 100 bought little with three times the gradient steps:
#   120k decisions at this ratio plateau at 22-24 on the tuning seeds from 50k on
#   (budget_120k), a ratio of 1 over the 40k decisions ends at 25.6 (update_to_data_1).
tether_env/RigidTetherRetrieval-v0:
  n_timesteps: 40000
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
  use_sde: true
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3}

tether_env/FlexibleTetherRetrieval-v0:
  n_timesteps: 25000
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
  use_sde: true
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3}

tether_env/F15Fault-v0:
  # The hard-over scenario and the privileged observation of ppo.yml's F-15 entry. Few random
  # warm-up decisions (uniformly random surfaces lose the aircraft within seconds).
  n_timesteps: 10000
  n_envs: 4
  policy: MlpPolicy
  scenario: hard_over
  env_kwargs:
    observation: state
  wrappers:
    - controllers.f15.PrivilegedObservation
    - agents.wrappers.ActionRepeat: {repeat: 5}
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: trim}
  normalize: {norm_obs: true, norm_reward: false}
  reward_floor: -1000.0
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
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3}
