# Variants compared by scripts/search.py on a training seed (scored on the tuning seeds, never
# on the evaluation seeds): environment id -> algorithm -> variant -> keys replacing those of
# the algorithm's entry in agents/configs/<algo>.yml ({} would be that entry unchanged).
#
# The variants are written relative to the shipped entries, except where a variant became the
# entry: the rigid tether's PPO, SAC and TD3 variants and the F-15's PPO and TD3 variants are
# relative to agents/configs/search/ppo_gsde_recipe.yml, sac_gsde_recipe.yml and
# td3_40k_recipe.yml, the configs shipped before (their pages are written with --base-config
# <that file>). The F-15's SAC variants ran on the entry that sac_gsde_recipe.yml keeps; their
# page, written before the shipped entry took the variant no_floor_norm_reward_gsde_-1_100k,
# names agents/configs/sac.yml as it was then. The tethers' variants that list
# `reward_floor: null` ran before the reward floor (agents.vec_env.RewardFloor) was added: it
# came from the runs' training logs (PPO's value loss at 5e7 on training episodes costing 2e4);
# the shipped runs' learning curves are the test of the floor. The others ran with it; the
# F-15's list `reward_floor: null` to remove it.
tether_env/RigidTetherRetrieval-v0:
  ppo:
    without_floor:
      reward_floor: null
    batch_256:
      reward_floor: null
      batch_size: 256
    batch_256_no_target_kl:
      reward_floor: null
      batch_size: 256
      target_kl: null
    independent_noise:
      reward_floor: null
      batch_size: 256
      target_kl: null
      use_sde: false
      policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
    norm_reward:
      reward_floor: null
      batch_size: 256
      normalize: {norm_obs: true, norm_reward: true}
    # With the floor: twice the shipped budget, the learning rate falling linearly to 0 (rl-zoo's
    # lin_ schedules, against the late collapses), with and without target_kl.
    lr_linear_400k:
      n_timesteps: 400000
      learning_rate: lin_3e-4
    lr_linear_400k_no_target_kl:
      n_timesteps: 400000
      learning_rate: lin_3e-4
      target_kl: null
    # With the floor: the actions squashed by tanh (SB3's squash_output, for gSDE). The collapsed
    # runs tumble with the action pinned at -1, the policy's mean far beyond the bound, where the
    # clipped action no longer depends on it; squashed, the bound is in the distribution.
    squashed_actions:
      policy_kwargs: {net_arch: [64, 64], log_std_init: -2, squash_output: true}
    # SB3's PPO defaults with the shipped wrappers and observation normalisation: one env,
    # 2,048 decisions per update, independent Gaussian noise from log std 0, no target_kl and no
    # floor, at 400k decisions (the budget of the issue's reported run, 8.6-8.7 on the nominal
    # start).
    sb3_defaults_400k:
      n_timesteps: 400000
      n_envs: 1
      n_steps: 2048
      batch_size: 64
      target_kl: null
      use_sde: false
      sde_sample_freq: -1
      reward_floor: null
      policy_kwargs: {net_arch: [64, 64], log_std_init: 0.0}
  sac:
    without_floor:
      reward_floor: null
    without_floor_no_gsde:
      reward_floor: null
      use_sde: false
      policy_kwargs: {net_arch: [64, 64]}
    without_floor_fixed_entropy:
      reward_floor: null
      ent_coef: 0.001
    without_floor_policy_warm_up:
      reward_floor: null
      use_sde_at_warmup: true
    # With the floor, at about three times the shipped gradient steps: a longer run at the same
    # update-to-data ratio (1 step per 4 decisions), or the shipped decisions at a ratio of 1.
    budget_120k:
      n_timesteps: 120000
    update_to_data_1:
      gradient_steps: 4
    # PPO learned the retrieval once its exploration was wide and independent (search variant
    # sb3_defaults_400k); the same change for SAC: SB3's state-dependent Gaussian instead of gSDE
    # from log std -3.
    independent_noise_120k:
      n_timesteps: 120000
      use_sde: false
      policy_kwargs: {net_arch: [64, 64]}
    independent_noise_400k:
      n_timesteps: 400000
      use_sde: false
      policy_kwargs: {net_arch: [64, 64]}
    # The shipped entry (independent noise, 150k decisions) with one change each: 3-step
    # returns (SB3's n_steps), the learning rate falling linearly to 0, SB3's default network
    # (256 x 256) or a lower entropy target (-3: about a seventh of the default's action noise).
    independent_noise_150k_3_step:
      n_timesteps: 150000
      use_sde: false
      n_steps: 3
      policy_kwargs: {net_arch: [64, 64]}
    independent_noise_150k_lr_linear:
      n_timesteps: 150000
      use_sde: false
      learning_rate: lin_7.3e-4
      policy_kwargs: {net_arch: [64, 64]}
    independent_noise_150k_256_256:
      n_timesteps: 150000
      use_sde: false
      policy_kwargs: {net_arch: [256, 256]}
    independent_noise_150k_target_entropy_-3:
      n_timesteps: 150000
      use_sde: false
      target_entropy: -3.0
      policy_kwargs: {net_arch: [64, 64]}
  td3:
    without_floor:
      reward_floor: null
    without_floor_noise_0.2:
      reward_floor: null
      action_noise_std: 0.2
    without_floor_short_warm_up:
      reward_floor: null
      learning_starts: 1000
    # With the floor: three times the shipped decisions, with the shipped and a wider action
    # noise (the wider exploration PPO needed, above).
    budget_120k:
      n_timesteps: 120000
    noise_0.3_120k:
      n_timesteps: 120000
      action_noise_std: 0.3
    # The shipped entry (120k decisions) with one change each: 3-step returns, the learning
    # rate falling linearly to 0, half the action noise.
    budget_120k_3_step:
      n_timesteps: 120000
      n_steps: 3
    budget_120k_lr_linear:
      n_timesteps: 120000
      learning_rate: lin_1e-3
    budget_120k_noise_0.05:
      n_timesteps: 120000
      action_noise_std: 0.05
    # The shipped entry's learning curves still fell at 240k decisions: rl-zoo's update-to-data
    # ratio of 1 (four gradient steps per vector step of four envs) and the wider network the
    # SAC search preferred (SB3's SAC default), each at 120k decisions.
    update_to_data_1_120k:
      n_timesteps: 120000
      gradient_steps: 4
    net_256_256_120k:
      n_timesteps: 120000
      policy_kwargs: {net_arch: [256, 256]}
tether_env/F15Fault-v0:
  ppo:
    without_floor_batch_256:
      reward_floor: null
      batch_size: 256
    norm_reward:
      reward_floor: null
      batch_size: 256
      normalize: {norm_obs: true, norm_reward: true}
    # SB3's PPO defaults as on the tethers (one env, 2,048 decisions per update, batch 64), at
    # five times the shipped decisions, without the floor and with the returns normalised. The
    # floor (-1,000 per decision) makes a loss of control cheaper than flying on badly (about
    # -180 per decision at 60 deg of bank for the ~200 decisions left), so it rewards the crash;
    # without it a loss of control costs what flying on from there would, and the return's
    # scale (to -4e5) needs the normalisation. Exploration from log std -1 and -2 (7 and 3 deg
    # of stabilator). sb3_defaults_200k, still improving at 200k, was continued (--timesteps
    # 400000) and stopped at 300k decisions.
    sb3_defaults_200k:
      n_timesteps: 200000
      n_envs: 1
      n_steps: 2048
      batch_size: 64
      reward_floor: null
      normalize: {norm_obs: true, norm_reward: true}
      policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
    sb3_defaults_200k_log_std_-2:
      n_timesteps: 200000
      n_envs: 1
      n_steps: 2048
      batch_size: 64
      reward_floor: null
      normalize: {norm_obs: true, norm_reward: true}
      policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}
  # The lesson of PPO's sb3_defaults_200k (no floor, returns normalised, wider independent
  # exploration) for the off-policy algorithms, at ten times their shipped decisions.
  sac:
    no_floor_norm_reward_100k:
      n_timesteps: 100000
      reward_floor: null
      normalize: {norm_obs: true, norm_reward: true}
      use_sde: false
      policy_kwargs: {net_arch: [64, 64]}
    # SAC's independent noise starts near log std 0, as wide as the surfaces' travel; gSDE keeps
    # a set initial width: log std -1, PPO's. Its training episodes still lengthening at 100k,
    # it was continued (--timesteps 300000, 500000, then 650000).
    no_floor_norm_reward_gsde_-1_100k:
      n_timesteps: 100000
      reward_floor: null
      normalize: {norm_obs: true, norm_reward: true}
      policy_kwargs: {net_arch: [64, 64], log_std_init: -1}
  td3:
    no_floor_norm_reward_100k:
      n_timesteps: 100000
      reward_floor: null
      normalize: {norm_obs: true, norm_reward: true}
      action_noise_std: 0.2
    # The same at the entry's action noise (0.05, about 1.5 deg of stabilator) and at twice it,
    # for the 300k decisions that SAC and PPO took to leave the crash's cost. The second was
    # stopped at 50k decisions, still at the crash's cost, to free the cores for the shipped
    # runs once the first had left it.
    no_floor_norm_reward_300k:
      n_timesteps: 300000
      reward_floor: null
      normalize: {norm_obs: true, norm_reward: true}
    no_floor_norm_reward_noise_0.1_300k:
      n_timesteps: 300000
      reward_floor: null
      normalize: {norm_obs: true, norm_reward: true}
      action_noise_std: 0.1
