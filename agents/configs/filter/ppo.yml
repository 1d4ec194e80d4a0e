# PPO trained on the square-root UKF's estimates: the measurement-observation tether envs with
# agents.wrappers.FilteredObservation in front of the agent (the same filter as the benchmark's
# "+filter" policies, controllers.tether.estimation.tether_filter_factory). Otherwise the
# hyperparameters of ../ppo.yml. Each seed starts from the state-trained agent of the same seed
# (init_from) and trains on estimates for ~200k (rigid) / ~100k (flexible) more steps: from
# scratch, 400k steps on estimates left seed 0 at the tumbling cost (151 on the evaluation seeds;
# the state-trained seeds stood at 86-119 at 400k and needed ~1M). n_timesteps is the total, the
# state-trained steps included.
tether_env/RigidTetherRetrieval-v0:
  n_timesteps: 1200000
  init_from: agents/pretrained/ppo/tether_env_RigidTetherRetrieval-v0/seed{seed}
  n_envs: 8
  policy: MlpPolicy
  scenario: perturbed
  env_kwargs:
    observation: measurement
  wrappers:
    - agents.wrappers.FilteredObservation
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}

tether_env/FlexibleTetherRetrieval-v0:
  n_timesteps: 600000
  init_from: agents/pretrained/ppo/tether_env_FlexibleTetherRetrieval-v0/seed{seed}
  n_envs: 4
  policy: MlpPolicy
  scenario: perturbed
  env_kwargs:
    observation: measurement
  wrappers:
    - agents.wrappers.FilteredObservation
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 0.0003
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
