# PhantomSwitching-v1 with PPO: the defaults of `phantom-mmac train --task switching --algo ppo`.
# Keys: docs/training.md and docs/switching_task.md. A user --config file overrides any subset.
# A timestep is one decision (decision_steps control steps, 50 ms); an episode is 480 of them.
total_timesteps: 300000     # decisions over all envs (≈ 80 episodes per env; PPO rounds up)
n_envs: 8                   # plants stepped together (one batched call)
seed: 0                     # training env i uses root seed seed + i; also seeds torch/numpy
torch_threads: 1            # the machine has 2 cores; one for the simulation, one for torch
device: cpu
env:                        # keyword arguments of PhantomSwitching-v1
  controller: mm_instant_ofb  # Algorithm 2 on the observer (Theorem 3): there resets matter
                            # most (4.5x smaller error than CAOFB); state feedback:
                            # switching_dqn_sf.yaml
  controller_overrides: {}
  decision_steps: 10        # control steps per decision: 50 ms
  n_candidates: 8           # candidates offered (lowest ΔW first); actions 0 … 8
  randomize: true           # randomized plants: the agent must generalise
normalize:                  # VecNormalize (null for none)
  norm_obs: false           # the observation is already scaled to order one
  norm_reward: true         # returns are O(10³) per episode; PPO's value fit wants O(1)
  clip_obs: 10.0
  clip_reward: 10.0
algo:                       # keyword arguments of stable_baselines3.PPO
  policy: MlpPolicy
  learning_rate: 3.0e-4
  n_steps: 256              # per env: 2048 decisions per rollout
  batch_size: 256
  n_epochs: 10
  gamma: 0.99               # a horizon of ≈ 100 decisions (5 s)
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01            # keep exploring the K + 1 choices
  policy_kwargs:
    net_arch: [64, 64]
eval:                       # EvalCallback on held-out seeds; keeps best/model.zip
  freq: 50000               # timesteps between evaluations (0: none)
  n_episodes: 8
  n_envs: 8
  seed: 1000000             # eval env j uses root seed seed + j (never a training seed)
  deterministic: true
final_eval:                 # after training: final, best and baseline (keep = CAC) agents
  n_episodes: 16
  seed: 2000000
checkpoint:
  freq: 50000               # timesteps between checkpoints
  keep: 2                   # checkpoint folders kept
