# rl-zoo3 hyperparameters of SAC for the continuous-action phantom_mmac ids:
#   python -m rl_zoo3.train --algo sac --env PhantomTracking-v1 --gym-packages phantom_mmac \
#       -conf phantom_mmac/train/zoo/sac.yml
# Episodes are 4800 steps; gamma = 0.99 (a ~0.5 s horizon). Observations are normalised; the
# replay buffer keeps raw rewards, so they are normalised too (a fall costs up to 2.2e6).
PhantomTracking-v1: &tracking
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 8
  gradient_steps: 8
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[64, 64])"

PhantomTrackingRandomized-v1: *tracking

PhantomResidual-v1:
  <<: *tracking
  n_timesteps: !!float 2e5
  learning_starts: 2000
  normalize: false          # residual observations are scaled already (docs/training.md)
