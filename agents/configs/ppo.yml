# PPO hyperparameters keyed by environment id (rl-zoo layout). `scenario` names the training
# environment's scenario (tether_env.scenarios), `env_kwargs` add to it, `wrappers` are applied in order, `normalize` is VecNormalize's keyword
# arguments (false to disable). Everything else goes to stable_baselines3.PPO.
tether_env/RigidTetherRetrieval-v0:
  # Measured on this task: reward normalisation (norm_reward) stalls learning at the tumbling
  # cost (~130 at 500k steps); without it, and with the agent's zero action centred on the hold
  # tension, the cost falls to ~33-50 by 350-450k steps.
  n_timesteps: 1000000
  n_envs: 8
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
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
  n_timesteps: 500000
  n_envs: 4
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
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

tether_env/F15Fault-v0:
  # Trained on the hard-over fault (left stabilator to +5 deg at U[8, 12] s, 30 s episodes), the
  # harder of the benchmark's two scenarios. The observation is the privileged 20-component
  # layout of the filter's estimate (true flight state in Euler coordinates, true k and b of
  # both stabilator halves), so that the same agent also runs behind the SR-UKF ("rl+filter").
  n_timesteps: 100000
  n_envs: 4
  policy: MlpPolicy
  scenario: hard_over
  env_kwargs:
    observation: state
  wrappers:
    - controllers.f15.PrivilegedObservation
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: trim}
  normalize: {norm_obs: true, norm_reward: false}
  # Small exploration noise (log-std -3: about 1.3 deg of stabilator): at the default noise the
  # dithering surfaces lose the aircraft within seconds, and every episode teaches only the crash.
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
