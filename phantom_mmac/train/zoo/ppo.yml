# rl-zoo3 hyperparameters of PPO for the phantom_mmac ids (Stable-Baselines3 2.x):
#   python -m rl_zoo3.train --algo ppo --env PhantomTracking-v1 --gym-packages phantom_mmac \
#       -conf phantom_mmac/train/zoo/ppo.yml
# Episodes are 4800 control steps (24 s at 5 ms; PhantomSwitching-v1: 480 decisions of 50 ms):
# gamma = 0.99 looks ~100 steps (0.5 s) ahead, about the tracking loop's settling time, and
# n_steps spans 1024 steps per env, a fifth of an episode, so advantages see whole transients.
# Rewards are normalised (VecNormalize): a step costs up to 469, a fall up to 2.2e6.
PhantomTracking-v1: &tracking
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 1024
  batch_size: 256
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  # torques are bounded at ±(0.38, 0.32, 0.32) N·m: an initial std of e^-2 ≈ 0.14 N·m
  # explores inside the limits instead of sitting on them
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

PhantomTrackingRandomized-v1: *tracking

PhantomResidual-v1:
  <<: *tracking
  n_timesteps: !!float 1e6
  # actions are residuals in [-1, 1] (× 0.05 N·m): start small, around the base controller
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

PhantomSwitching-v1:
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  normalize: "{'norm_obs': False, 'norm_reward': True}"
  n_steps: 240              # half an episode of decisions per env
  batch_size: 240
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.01
  learning_rate: !!float 3e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
