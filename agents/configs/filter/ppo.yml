# PPO trained on the square-root UKF's estimates: the measurement-observation tether envs with
# agents.wrappers.FilteredObservation in front of the agent (the same filter as the benchmark's
# "+filter" policies, controllers.tether.estimation.tether_filter_factory; the filter sees every
# sample, the agent decides every 10th). Otherwise the hyperparameters of ../ppo.yml. Each seed
# starts from the state-trained agent of the same seed (init_from, its selected checkpoint) and
# trains on estimates for n_timesteps more decisions; the training cost reported includes the
# state-trained run.
tether_env/RigidTetherRetrieval-v0:
  n_timesteps: 30000
  init_from: agents/pretrained/ppo/tether_env_RigidTetherRetrieval-v0/seed{seed}
  n_envs: 1
  policy: MlpPolicy
  scenario: perturbed
  env_kwargs:
    observation: measurement
  wrappers:
    - agents.wrappers.FilteredObservation
    - agents.wrappers.ActionRepeat: {repeat: 10}
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: 0.0}

tether_env/FlexibleTetherRetrieval-v0:
  n_timesteps: 20000
  init_from: agents/pretrained/ppo/tether_env_FlexibleTetherRetrieval-v0/seed{seed}
  n_envs: 1
  policy: MlpPolicy
  scenario: perturbed
  env_kwargs:
    observation: measurement
  wrappers:
    - agents.wrappers.FilteredObservation
    - agents.wrappers.ActionRepeat: {repeat: 10}
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: 0.0}
