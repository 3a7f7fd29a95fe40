# rl-zoo3 hyperparameters of HierarchicalSAC (HIRO / SHIRO), algo key `hsac` (see docs/guide/zoo.md).
#
#   python -m sb3_shiro.zoo train --algo hsac --env ShiroAntMaze-v0            # this file is the default -conf
#   python -m sb3_shiro.zoo train --algo hsac --env ShiroAntMaze-v0 --variant hiro
#   python -m sb3_shiro.zoo train --algo hsac --env ShiroAntMaze-v0 --hyperparams variant:"'shiro-bl'"  # zoo's override
#   python -m sb3_shiro.zoo train --algo hsac --env ShiroAntMaze-v0 --variant shiro-hl-learned+code   # SHIRO's code
#
# The ablation variant is one hyperparameter, `variant` (HierarchicalSAC.VARIANTS):
#   hiro              TD3 / TD3
#   shiro-hl          SAC alpha_high = 1.0 constant / TD3
#   shiro-hl-learned  SAC alpha_high learned from 1.0 / TD3            (the default below)
#   shiro-ll          TD3 / SAC alpha_low = 0.1 constant
#   shiro-ll-learned  TD3 / SAC alpha_low learned from 0.1
#   shiro-bl          SAC 1.0 / SAC 0.1, both constant
#   shiro-bl-learned  SAC / SAC, both learned from 1.0 / 0.1
# Learned temperatures: target entropy -dim(level's action) (-15 high for the Ant, -8 low), Adam lr 3e-5 on
# log alpha (SHIRO's code). The temperatures are left to the preset on purpose: an explicit high_ent_coef here
# would be rejected when a variant makes that level TD3. TD3 levels: exploration std 1.0 in the level's own
# units (HIRO's code), target smoothing 0.2 clipped at 0.5, policy delay 2.
# `reference` chooses where SHIRO's paper text and its code differ (docs/guide/shiro_code.md, the table of
# choices): `paper` (the default; the commented `reference` line below) or `shiro-code`, whose SAC levels keep TD3's scaffolding (policy_delay above, the first
# critic in the actor's loss), pfrl's temperature loss, 256x256 xavier actors, and score the correction by the
# mode action (`--variant PRESET+code` sets it).
#
# Everything else is the paper's (HIRO appendix C.1/C.2 and its TF code; = HierarchicalSAC's defaults, written
# out for readers). Budgets (n_timesteps; override with -n):
#   AntMaze 5e6: HIRO "requires only a few million environment steps"; the first author's PyTorch port learns
#     AntMaze at about 2M, so 5M leaves room to converge (Table 1 reports the best policy within 10M).
#   AntPush, AntFall 1e7: Table 1's budget; re-implementations only start learning these at about 8M.
#   PointMaze 5e4 (not a paper task): learns in minutes on a CPU with 64x64 nets.
# Evaluation (paper: deterministic, success = distance < 5 on the last step; AntMaze on the fixed goal (0, 16))
# is the zoo's --eval-freq/--eval-episodes; add --eval-env-kwargs eval_mode:True for the fixed goal.
#
# The low level's KL constraint (SHIRO's appendix; off here, as in the paper's runs): add to an entry
#   low_kl_coef: 1.0        # soft: each low-level actor step minimises its loss + coef * KL(pi_new || pi_old)
#   low_kl_target: 1.0e-4   # or hard: mean KL per actor update <= epsilon (a learned multiplier)
#   low_kl_multiplier_lr: 0.01   # with low_kl_target only (the multiplier's learning rate)
# -optimize then also tunes the one given, within 10x either side of its value.

ShiroAntMaze-v0: &ant
  n_timesteps: !!float 5e6
  policy: GoalMlp
  variant: shiro-hl-learned
  # reference: shiro-code        # the SAC levels as SHIRO's code runs them (or --variant PRESET+code); default paper
  learning_rate: 0.001            # critics of both levels (constant)
  actor_learning_rate: 0.0001     # actors of both levels
  ent_coef_learning_rate: 3.0e-5  # learned temperatures only
  buffer_size: 200000             # low-level transitions; the high-level buffer holds as many segments
  learning_starts: 2500           # uniform random actions and one random subgoal per period before this
  batch_size: 100                 # both levels
  tau: 0.005
  gamma: 0.99
  train_freq: 1                   # low level: one update per env step ...
  gradient_steps: 1
  subgoal_freq: 10                # ... high level: a decision every c = 10 steps, an update every c low-level updates
  high_reward_scale: 0.1          # times the sum of the c env rewards
  low_reward_scale: 1.0           # times -||s + g - s'||
  target_policy_noise: 0.2        # TD3 levels
  target_noise_clip: 0.5
  policy_delay: 2                 # TD3 levels (and SAC levels with reference shiro-code)
  critic_loss: huber              # HIRO's and SHIRO's code
  off_policy_correction: true     # HIRO's subgoal relabelling, 10 candidates
  n_candidates: 10
  policy_kwargs: "dict(net_arch=[300, 300])"   # every actor and critic; high_net_arch / low_net_arch per level
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  callback:
    # kl/low_mean, kl/low_max (the KL itself: train/low_kl), measured as the model's kl_interval (10 low-level actor
    # updates) and kl_probe_size (256) say: set those as hyperparameters (-params kl_interval:5), not here
    - sb3_shiro.callbacks.KLDivergenceCallback
    - sb3_shiro.callbacks.TemperatureCallback     # temperature/{high,low}_target_entropy (the temperature: train/{level}_ent_coef)

ShiroAntPush-v0:
  <<: *ant
  n_timesteps: !!float 1e7

ShiroAntFall-v0:
  <<: *ant
  n_timesteps: !!float 1e7

ShiroPointMaze-v0:
  <<: *ant
  n_timesteps: !!float 5e4
  policy_kwargs: "dict(net_arch=[64, 64])"

# gymnasium-robotics' mazes, no wrapper: their observation has no x, y (only achieved_goal has them), so the
# subgoals live in achieved_goal; limits +-5 for the AntMaze (HIRO's +-10 for cells of 8, here cells of 4), +-1 for
# the point (it covers about 0.4 in a 10-step period). They report info["success"] (SB3's EvalCallback, which looks
# for is_success only, records no successes for them: use sb3-shiro train, or HierarchyEvalCallback, for the rate).
AntMaze_UMaze-v5:
  <<: *ant
  subgoal_key: achieved_goal
  subgoal_limits: [5.0, 5.0]
  monitor_kwargs: "dict(info_keywords=('success',))"

PointMaze_Medium-v3:
  <<: *ant
  n_timesteps: !!float 1e5
  subgoal_key: achieved_goal
  subgoal_limits: [1.0, 1.0]
  policy_kwargs: "dict(net_arch=[64, 64])"
  monitor_kwargs: "dict(info_keywords=('success',))"
