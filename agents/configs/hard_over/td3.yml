# The first of two stages of TD3 on the F-15 (the second: ../td3.yml's F-15 entry):
# the hard-over alone. The hyperparameters of ../td3.yml; its header says where they come
# from. The runs of this stage are shipped under agents/pretrained/hard_over/td3/ (trained
# with ../td3.yml at the git revision in their metadata, where this entry was that file's).
tether_env/F15Fault-v0:
  # The hard-over scenario and the privileged observation of ppo.yml's F-15 entry; few random
  # warm-up decisions and small action noise (about 1.5 deg of stabilator).
  # PPO's F-15 lesson (no reward floor, the returns normalised: hard_over/sac.yml) at this
  # small noise: search variant no_floor_norm_reward_300k on seed 100
  # (agents/configs/search/td3_*F15*.md) scored above the crash's cost (~5e4 on the tuning
  # seeds) at most evaluations up to 290k decisions and 1.7e4 at 300k, where it stopped; with
  # action noise 0.2 it never left the crash's cost in 100k. SAC's search run took 440k
  # decisions to settle at 3e3-1e4; hence SAC's 600k decisions.
  n_timesteps: 600000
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
