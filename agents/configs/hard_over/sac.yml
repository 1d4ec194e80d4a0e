# The first of two stages of SAC on the F-15 (the second: ../sac.yml's F-15 entry):
# the hard-over alone. The hyperparameters of ../sac.yml; its header says where they come
# from. The runs of this stage are shipped under agents/pretrained/hard_over/sac/ (trained
# with ../sac.yml at the git revision in their metadata, where this entry was that file's).
tether_env/F15Fault-v0:
  # The hard-over scenario and the privileged observation of ppo.yml's F-15 entry. Few random
  # warm-up decisions (uniformly random surfaces lose the aircraft within seconds).
  # PPO's F-15 lesson (search variant no_floor_norm_reward_gsde_-1_100k, seed 100,
  # agents/configs/search/sac_*F15*.md):
  # - no reward floor (it makes a loss of control cheaper than flying on badly);
  # - the returns normalised (VecNormalize's norm_reward: they reach -4e5 per episode);
  # - gSDE from log std -1 (about 7 deg of stabilator, PPO's; the former entry's was -3).
  # On seed 100 that variant scored 2e4-9e4 on the tuning seeds from 100k to 410k decisions (a
  # crash costs ~5e4), 3e3-1e4 from 440k on; its training episodes flew all 300 decisions from
  # 430k; its best checkpoint (620k decisions, 45 min) flies the hard-over on all 10 tuning
  # seeds at 2.9e3 (LQR: ~600). Hence 600k decisions. The shipped seeds 0-4 (five at once on
  # two cores, ~47 core-minutes each) chose checkpoints at 560k-600k, their curves still falling.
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
