# The TD3 configs as shipped until the rigid tether's entry took 120k decisions (search variant
# budget_120k; agents/configs/td3.yml is the shipped file): the base of the rigid tether's and
# the F-15's TD3 search variants in agents/configs/search.yml (its F-15 entry was shipped until
# the F-15's took the search variant no_floor_norm_reward_300k), kept so that each variant's
# listed changes still mean what they meant when it ran. The comments below are those of that
# time.
#
# TD3 hyperparameters keyed by environment id (rl-zoo layout); see ppo.yml for the keys, the
# decision rate (ActionRepeat), the discount and the episode end, which TD3 shares.
# `action_noise_std` is the std of SB3's NormalActionNoise on the normalised action.
#
# Where the values come from (rl-baselines3-zoo hyperparams/td3.yml, its pybullet entries, and
# the search on training seeds, agents/configs/search/td3_*.md):
# - gamma 0.99, learning rate 1e-3, learning_starts 10,000, Gaussian action noise 0.1: rl-zoo's
#   pybullet entries (HalfCheetah, Reacher, InvertedPendulumSwingup).
# - The search (agents/configs/search/td3_*.md, before the reward floor): no variant learned the
#   retrieval in 40-60k decisions (noise 0.1 or 0.2, a 1,000-decision warm-up): 130-170.
# - reward_floor -100 (-1,000 on the F-15) and the checkpoint selection: as in ppo.yml.
# - batch 256 and buffer 300,000 (rl-zoo: 100 and 1e6); update-to-data ratio 1/4 and [64, 64]
#   networks instead of rl-zoo's 1 and [400, 300], for the cost per gradient step measured on
#   this machine (see sac.yml).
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
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  action_noise_std: 0.1
  policy_kwargs: {net_arch: [64, 64]}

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
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  action_noise_std: 0.1
  policy_kwargs: {net_arch: [64, 64]}

tether_env/F15Fault-v0:
  # The hard-over scenario and the privileged observation of ppo.yml's F-15 entry; few random
  # warm-up decisions and small action noise (about 1.5 deg of stabilator).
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
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  action_noise_std: 0.05
  policy_kwargs: {net_arch: [64, 64]}
