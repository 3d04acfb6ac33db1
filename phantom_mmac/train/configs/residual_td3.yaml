# PhantomResidual-v1 with TD3: the defaults of `phantom-mmac train --task residual --algo td3`.
# Keys: docs/training.md. A user --config file overrides any subset of them.
total_timesteps: 200000
n_envs: 8
seed: 0
torch_threads: 1
device: cpu
env:                        # keyword arguments of PhantomResidual-v1
  base: mm_instant
  base_overrides: {}
  randomize: true
  residual_bound: 0.05      # N·m per joint at |a| = 1
  residual_weight: 0.1
normalize: null
algo:                       # keyword arguments of stable_baselines3.TD3
  policy: MlpPolicy
  learning_rate: 1.0e-3
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 8
  gradient_steps: 8
  action_noise_sigma: 0.1   # Gaussian exploration noise, in units of the residual bound
  policy_kwargs:
    net_arch: [64, 64]
eval:
  freq: 50000
  n_episodes: 8
  n_envs: 8
  seed: 1000000
  deterministic: true
final_eval:
  n_episodes: 16
  seed: 2000000
checkpoint:
  freq: 50000
  keep: 2
