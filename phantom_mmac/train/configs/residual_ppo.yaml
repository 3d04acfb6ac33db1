# PhantomResidual-v1 with PPO: the defaults of `phantom-mmac train --task residual --algo ppo`.
# Keys: docs/training.md. A user --config file overrides any subset of them.
total_timesteps: 500000     # environment steps over all envs (PPO rounds up to whole rollouts)
n_envs: 8                   # plants stepped together (one batched call)
seed: 0                     # training env i uses root seed seed + i; also seeds torch/numpy
torch_threads: 1            # the machine has 2 cores; one for the simulation, one for torch
device: cpu
env:                        # keyword arguments of PhantomResidual-v1
  base: mm_instant          # base controller (Algorithm 2)
  base_overrides: {}
  randomize: true           # randomized plants: the agent must generalise
  residual_bound: 0.05      # N·m per joint at |a| = 1
  residual_weight: 0.1      # reward penalty per unit Σ a²
normalize:                  # VecNormalize (null for none)
  norm_obs: false           # the observation is already scaled to order one
  norm_reward: true         # returns are O(10³) per episode; PPO's value fit wants O(1)
  clip_obs: 10.0
  clip_reward: 10.0
algo:                       # keyword arguments of stable_baselines3.PPO
  policy: MlpPolicy
  learning_rate: 3.0e-4
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0      # start with small exploration: the base controller is already good
eval:                       # EvalCallback on held-out seeds; keeps best/model.zip
  freq: 50000               # timesteps between evaluations (0: none)
  n_episodes: 8
  n_envs: 8
  seed: 1000000             # eval env j uses root seed seed + j (never a training seed)
  deterministic: true
final_eval:                 # after training: final, best and baseline agents
  n_episodes: 16
  seed: 2000000
checkpoint:
  freq: 50000               # timesteps between checkpoints
  keep: 2                   # checkpoint folders kept
