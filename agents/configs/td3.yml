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
# - reward_floor -100 on the tethers (none on the F-15: its entry) and the checkpoint
#   selection: as in ppo.yml.
# - batch 256 and buffer 300,000 (rl-zoo: 100 and 1e6); [64, 64] networks instead of rl-zoo's
#   [400, 300], for the cost per gradient step measured on this machine (see sac.yml), and an
#   update-to-data ratio of 1/4 (one gradient step per vector step of four envs) except on the
#   tethers, which take rl-zoo's 1.
tether_env/RigidTetherRetrieval-v0:
  # rl-zoo's update-to-data ratio of 1 (gradient_steps 4 with four envs), search variant
  # update_to_data_1_120k: 12-14 on the tuning seeds of seed 100 from 60k decisions on, one
  # relapse to 26, 12.0 at best, where the ratio of 1/4 (budget_120k) touched 10.2 at 60k but
  # sat at 15-24 from 70k to 120k; [256, 256] networks (net_256_256_120k) reached 13.5 at the
  # end. Shipped at 240k decisions with the ratio of 1/4, the five runs' curves still fell at
  # the end (IQM 16.8 from the nominal start). At the ratio of 1 and 150k decisions (12-14 min
  # per run, three times the wall time per decision of the ratio of 1/4) two of the five runs
  # chose their last evaluations on the tuning seeds (IQM 12.1); resumed to 300k decisions
  # (`--timesteps 300000`), four of them chose a later checkpoint, the tuning-seed cost down
  # by 0.6-3.1.
  n_timesteps: 300000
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
  gradient_steps: 4
  action_noise_std: 0.1
  policy_kwargs: {net_arch: [64, 64]}

tether_env/FlexibleTetherRetrieval-v0:
  # The rigid tether's entry (same task, starts and decision horizon), without a search of
  # its own, at the 150k decisions it had before (14.5-17 min per run on this plant).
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
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  action_noise_std: 0.1
  policy_kwargs: {net_arch: [64, 64]}

tether_env/F15Fault-v0:
  # Two stages, as sac.yml's F-15 entry: the hard-over alone (hard_over/td3.yml, 600k
  # decisions), then every benchmark fault, one drawn per episode (scenario any_fault), for
  # 200k more decisions from each seed's hard-over agent (init_from: its selected checkpoint,
  # its normalisation, the replay buffer of its last checkpoint), with the first stage's
  # hyperparameters. The training cost reported includes the first stage. Measured: the five
  # lose the aircraft in 40-53 % of each fault's benchmark episodes; seeds 2 and 4 leave the
  # envelope within 2.3 s of every start, a crash cheaper than their flying on (docs/agents.md).
  n_timesteps: 200000
  init_from: agents/pretrained/hard_over/td3/tether_env_F15Fault-v0/seed{seed}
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
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  action_noise_std: 0.05
  policy_kwargs: {net_arch: [64, 64]}
