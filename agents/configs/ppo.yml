# PPO hyperparameters keyed by environment id (rl-zoo layout). `scenario` names the training
# environment's scenario (tether_env.scenarios), `env_kwargs` add to it, `wrappers` are applied in
# order, `normalize` is VecNormalize's keyword arguments (false to disable). Everything else goes
# to stable_baselines3.PPO. n_timesteps counts decisions (agent steps); a decision holds its
# action for `repeat` samples (agents.wrappers.ActionRepeat), so a run steps the plant about
# n_timesteps x repeat times (recorded as `samples`).
#
# Where the values come from (rl-baselines3-zoo, hyperparams/ppo.yml, and this project's
# measurements on training seeds; the search is agents/configs/search.yml, its results in
# agents/configs/search/):
# - Every entry is SB3's PPO defaults with the wrappers and normalisation below (the rigid
#   entry's and the F-15 entry's comments say why). The bullets on n_envs 8, gSDE, target_kl
#   and the reward floor describe the recipe all three shipped before (agents/configs/search/
#   ppo_gsde_recipe.yml).
# - repeat 10 on the tethers (126 decisions per 2-orbit episode of 1,257 samples): a hold of 10
#   samples costs the baseline law 9.936 -> 9.909 on the nominal start, a hold of 20 breaks it;
#   repeat 5 on the F-15 (10 decisions per second, 300 per 30 s flight): the short-period mode
#   is ~0.5 s, so 0.1 s holds still act inside it (rl-zoo: action repeat / frame skip for tasks
#   sampled faster than they need).
# - gamma 0.99: an effective horizon 1/(1 - gamma) = 100 decisions, about one episode (rl-zoo's
#   value for the pybullet and Minitaur tasks; 0.999, our former value, is for 1,000+-step tasks).
# - The fixed end of an episode is a termination (the tether and F-15 docstrings): no
#   bootstrapping past it; TimeFeature gives the agent the remaining time (rl-zoo's
#   TimeFeatureWrapper on the fixed-length pybullet tasks).
# - normalize: observations only on the tethers (rl-zoo normalises observations on the pybullet
#   tasks; reward normalisation stalled learning at the tumbling cost at one decision per
#   sample, and in the search: 137 at 200k decisions); observations and returns on the F-15.
# - n_epochs 10, gae_lambda 0.95, clip 0.2, learning rate 3e-4, ent_coef 0: rl-zoo's Minitaur /
#   InvertedPendulumSwingup entries (SB3's defaults); n_envs 8 (rl-zoo 8-16) with n_steps 256,
#   2,048 decisions (16 tether episodes) per update; batch 64 (SB3's default; rl-zoo 64-128).
# - net [64, 64] (SB3's default MlpPolicy), gSDE (use_sde, sde_sample_freq 4, log_std_init -2:
#   rl-zoo's pybullet entries), target_kl 0.02.
# - The search on training seed 100 (agents/configs/search/ppo_*.md): independent Gaussian noise
#   reached 14.2 at 125k decisions and collapsed to 450; gSDE fell to 17.4 and collapsed to
#   1,340 at 225k; target_kl 0.02 held 23-31 without collapsing; batch 64 learned twice as fast
#   (24 at 75k against 51) and reached 12.2, with a collapse to 125 and a recovery on the way.
# - Tried on the rigid tether with the reward floor and kept out: the learning rate falling
#   linearly to 0 (rl-zoo's lin_3e-4) without target_kl, search variant lr_linear_400k_no_target_kl
#   (9.63 on the tuning seeds at 180k decisions on seed 100, flat after). On training seeds 0-3
#   at 300k decisions three of the four collapsed for good to a tumble (~118) at 130-190k, the
#   falling rate unable to climb back; their selected checkpoints scored 10.8, 12.0, 12.4 and
#   10.5 on the tuning seeds against 10.7, 12.5, 9.6 and 12.1 for this recipe's, at 1.5 times
#   the decisions. With target_kl 0.02 the falling rate did worse on seed 100 (17.2 at the end).
# - Also kept out: the actions squashed by tanh (squash_output, search variant squashed_actions;
#   the collapsed runs tumble with the action pinned at -1, where a clipped action no longer
#   depends on the policy's mean): 14.9 at best on seed 100 at 110k decisions, then drifting up
#   to 19.4 at 200k, without a collapse.
# - reward_floor (agents.vec_env.RewardFloor, training only): the collapses coincide with
#   exploratory training episodes that cost 10^3-10^4 (a loss is charged its state's cost rate
#   for the time left), which drive the value loss to 5e7; clipping each decision's reward at
#   -100 (-1,000 on the F-15) bounds them, while a loss of the tether still costs more than
#   flying on (a loss of the aircraft does not: the F-15 entry).
# - The shipped agent is the checkpoint that scored best on the tuning seeds during training
#   (agents.training.train, selection_seeds), as rl-zoo's EvalCallback keeps its best model;
#   the learning curves show every evaluation, and a dot on the checkpoint shipped.
# - CenteredAction puts the agent's zero action on the hold tension (tether) or the trim (F-15).
tether_env/RigidTetherRetrieval-v0:
  # SB3's PPO defaults (one env, 2,048 decisions per update, independent Gaussian noise from
  # log std 0, no target_kl), with the wrappers and observation normalisation above and no
  # reward floor: search variant sb3_defaults_400k, 8.1 on the tuning seeds from 270k decisions
  # on seed 100, without a collapse, where the gSDE recipe (still the flexible tether's, below)
  # reached 9.6 at best.
  n_timesteps: 400000
  n_envs: 1
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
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
  # The rigid tether's recipe (SB3's PPO defaults, above), carried over without a search of its
  # own: the same task, start distribution, decision horizon and observation layout, with the
  # tether's stretch modes added to the plant.
  n_timesteps: 400000
  n_envs: 1
  policy: MlpPolicy
  scenario: perturbed
  wrappers:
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

tether_env/F15Fault-v0:
  # Trained on the hard-over fault (left stabilator to +5 deg at U[8, 12] s, 30 s flights), the
  # harder of the benchmark's two scenarios. The observation is the privileged 20-component
  # layout of the filter's estimate (true flight state in Euler coordinates, true k and b of
  # both stabilator halves), so that the same agent also runs behind the SR-UKF ("rl+filter").
  # SB3's PPO defaults as on the tethers, except (search variant sb3_defaults_200k, seed 100):
  # - no reward floor: at -1,000 per decision it makes a loss of control cheaper than flying on
  #   badly (about -180 per decision at 60 deg of bank, for the ~200 decisions left), so it
  #   rewards the crash; without it a loss of control costs what flying on from there would;
  # - the returns normalised (VecNormalize's norm_reward): they reach -4e5 per episode;
  # - log_std_init -1 (about 7 deg of stabilator): from -2 (3 deg) the search's run stayed at
  #   the crash's cost for 200k decisions (variant sb3_defaults_200k_log_std_-2).
  # On seed 100 the tuning-seed cost fell from the crash's (5e4) at 120k decisions to 700-1,300
  # (the fault-unaware LQR's level) at 250k-300k, still falling; hence 400k decisions.
  n_timesteps: 400000
  n_envs: 1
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
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
