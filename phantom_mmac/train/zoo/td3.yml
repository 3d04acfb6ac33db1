# rl-zoo3 hyperparameters of TD3 for the continuous-action phantom_mmac ids:
#   python -m rl_zoo3.train --algo td3 --env PhantomTracking-v1 --gym-packages phantom_mmac \
#       -conf phantom_mmac/train/zoo/td3.yml
# Episodes are 4800 steps; gamma = 0.99 (a ~0.5 s horizon); observations and rewards normalised.
PhantomTracking-v1: &tracking
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  learning_rate: !!float 1e-3
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  train_freq: 8
  gradient_steps: 8
  noise_type: normal
  noise_std: 0.1            # of the action range: ±0.03 N·m of exploration
  policy_kwargs: "dict(net_arch=[64, 64])"

PhantomTrackingRandomized-v1: *tracking

PhantomResidual-v1:
  <<: *tracking
  n_timesteps: !!float 2e5
  learning_starts: 2000
  normalize: false
