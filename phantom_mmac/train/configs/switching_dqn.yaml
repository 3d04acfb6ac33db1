# PhantomSwitching-v1 with DQN: the defaults of `phantom-mmac train --task switching --algo dqn`.
# Keys: docs/training.md and docs/switching_task.md. A user --config file overrides any subset.
# A timestep is one decision (decision_steps control steps, 50 ms); an episode is 480 of them.
total_timesteps: 200000     # decisions over all envs
n_envs: 8                   # plants stepped together (one batched call)
seed: 0                     # training env i uses root seed seed + i; also seeds torch/numpy
torch_threads: 1
device: cpu
env:                        # keyword arguments of PhantomSwitching-v1
  controller: mm_instant_ofb  # Algorithm 2 on the observer (Theorem 3): there resets matter
                            # most (4.5x smaller error than CAOFB); state feedback:
                            # switching_dqn_sf.yaml
  controller_overrides: {}
  decision_steps: 10        # control steps per decision: 50 ms
  n_candidates: 8
  randomize: true
normalize:                  # VecNormalize; off-policy SB3 stores raw rewards, normalises samples
  norm_obs: false
  norm_reward: true
  clip_obs: 10.0
  clip_reward: 10.0
algo:                       # keyword arguments of stable_baselines3.DQN
  policy: MlpPolicy
  learning_rate: 1.0e-4
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 64
  tau: 1.0
  gamma: 0.99
  train_freq: 4             # vector steps between updates (8 envs: 32 transitions)
  gradient_steps: 4         # one gradient step per 8 transitions
  target_update_interval: 2000
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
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
