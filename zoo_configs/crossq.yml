# rl-zoo3 hyperparameters of flat sb3-contrib CrossQ on sb3_shiro's envs (a non-hierarchical baseline).
#
#   python -m sb3_shiro.zoo train --algo crossq --env ShiroAntMaze-v0  # this file is the default -conf for our ids
#
# Same budgets, networks (actor and critics), batch, buffer and warm-up as zoo_configs/sac.yml, so they compare
# one for one; the rest is sb3-contrib's CrossQ (lr 1e-3, Adam betas (0.5, 0.999), BatchRenorm momentum 0.01,
# policy delay 3, no target network, learned temperature; sb3-contrib's own default nets are (256, 256) for the
# actor and (1024, 1024) for the critics). CrossQ has no Dict policy: the Dict observation (achieved_goal,
# desired_goal, observation) is flattened into one vector, for evaluation too.

ShiroAntMaze-v0: &ant
  n_timesteps: !!float 5e6
  policy: MlpPolicy
  env_wrapper: gymnasium.wrappers.FlattenObservation
  buffer_size: 200000
  learning_starts: 2500
  batch_size: 100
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
