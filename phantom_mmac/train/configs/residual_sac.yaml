# PhantomResidual-v1 with SAC: the defaults of `phantom-mmac train --task residual --algo sac`.
# Keys: docs/training.md. A user --config file overrides any subset of them.
total_timesteps: 200000     # environment steps over all envs
n_envs: 8                   # plants stepped together (one batched call)
seed: 0                     # training env i uses root seed seed + i; also seeds torch/numpy
torch_threads: 1
device: cpu
env:                        # keyword arguments of PhantomResidual-v1
  base: mm_instant
  base_overrides: {}
  randomize: true
  residual_bound: 0.05      # N·m per joint at |a| = 1
  residual_weight: 0.1
normalize: null             # SAC's replay buffer keeps raw rewards; ent_coef adapts to the scale
algo:                       # keyword arguments of stable_baselines3.SAC
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 8             # vector steps between updates (8 envs: 64 transitions)
  gradient_steps: 8         # one gradient step per 8 transitions
  ent_coef: auto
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
