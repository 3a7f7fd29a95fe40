# rl-zoo3 hyperparameters of flat Stable-Baselines3 SAC on sb3_shiro's envs (the "no hierarchy" baseline).
#
#   python -m sb3_shiro.zoo train --algo sac --env ShiroAntMaze-v0     # this file is the default -conf for our ids
#
# Same budgets, networks, batch, buffer and warm-up as zoo_configs/hsac.yml, so the two compare one for one;
# the rest is SB3's SAC (lr 3e-4, learned temperature, target entropy -dim(action)). The policy sees the whole
# Dict observation (observation, achieved_goal, desired_goal) through SB3's CombinedExtractor.

ShiroAntMaze-v0: &ant
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  buffer_size: 200000
  learning_starts: 2500
  batch_size: 100
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[300, 300])"
  monitor_kwargs: "dict(info_keywords=('is_success',))"

ShiroAntPush-v0:
  <<: *ant
  n_timesteps: !!float 1e7

ShiroAntFall-v0:
  <<: *ant
  n_timesteps: !!float 1e7

ShiroPointMaze-v0:
  <<: *ant
  n_timesteps: !!float 5e4
  policy_kwargs: "dict(net_arch=[64, 64])"   # as hsac.yml's point maze
