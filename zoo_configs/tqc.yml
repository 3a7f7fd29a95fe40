# rl-zoo3 hyperparameters of flat sb3-contrib TQC on sb3_shiro's envs (a non-hierarchical baseline).
#
#   python -m sb3_shiro.zoo train --algo tqc --env ShiroAntMaze-v0     # this file is the default -conf for our ids
#
# Same budgets, networks, batch, buffer and warm-up as zoo_configs/sac.yml (and hsac.yml), so they compare one
# for one; the rest is sb3-contrib's TQC (lr 3e-4, 2 critics of 25 quantiles, 2 dropped per critic, learned
# temperature). The policy sees the whole Dict observation through SB3's CombinedExtractor.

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
