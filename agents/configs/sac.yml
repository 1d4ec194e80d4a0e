# SAC hyperparameters keyed by environment id (rl-zoo layout); see ppo.yml for the keys.
# Four environments feed one replay buffer: with train_freq 1 and gradient_steps 1 that is one
# gradient step per four transitions, a quarter of the gradient cost per sample, which is
# what lets three seeds per env train in minutes on two cores.
tether_env/RigidTetherRetrieval-v0:
  n_timesteps: 200000
  n_envs: 4
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 0.0003
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [64, 64]}

tether_env/FlexibleTetherRetrieval-v0:
  n_timesteps: 100000
  n_envs: 4
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
    - agents.wrappers.TimeFeature
    - agents.wrappers.CenteredAction: {center: -0.25}
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 0.0003
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  tau: 0.005
  policy_kwargs: {net_arch: [64, 64]}

tether_env/F15Fault-v0:
  # Trained on the hard-over fault (left stabilator to +5 deg at U[8, 12] s, 30 s episodes), the
  # harder of the benchmark's two scenarios. The observation is the privileged 20-component
  # layout of the filter's estimate (true flight state in Euler coordinates, true k and b of
  # both stabilator halves), so that the same agent also runs behind the SR-UKF ("rl+filter").
  n_timesteps: 50000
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
  # Small initial entropy weight and few random warm-up steps, for the same reason as PPO's small
  # log-std (see ppo.yml): uniformly random surfaces lose the aircraft within seconds.
  learning_rate: 0.0003
  buffer_size: 300000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.995
  ent_coef: auto_0.01
  tau: 0.005
  policy_kwargs: {net_arch: [64, 64]}
