# A hyper-parameter search for the residual SAC agent on mm_instant (Algorithm 2):
#   phantom-mmac sweep --config examples/sweeps/residual_sac.yaml --trials 24
#   phantom-mmac sweep ... --scheduler tcp://HOST:8786       # the trials on a Dask cluster
# Every trial is a `phantom-mmac train --task residual --algo sac` run with the shipped
# phantom_mmac/train/configs/residual_sac.yaml, the keys under `config:` and the trial's
# values of the `search:` keys; its run folder is SWEEP/trials/<number>/.
study_name: residual_sac
task: residual
algo: sac
config:
  # A quarter of the shipped 200 000 steps (the shipped agent's best model was its 50 000-step
  # one). One trial (batch 512, 4 gradient steps, [128, 128]) took 178 s on the shared 2-core
  # machine under load; the cost grows with gradient_steps, batch_size and the net width.
  total_timesteps: 50000
  eval: {freq: 25000}
  final_eval: {n_episodes: 16, seed: 2000000}   # held-out plants (no training or eval seed)
search:
  algo.learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  algo.gamma: {type: float, low: 0.95, high: 0.995}
  algo.tau: {type: float, low: 0.002, high: 0.05, log: true}
  algo.batch_size: {type: categorical, choices: [128, 256, 512]}
  algo.gradient_steps: {type: int, low: 2, high: 16, log: true}   # per train_freq = 8 steps
  algo.policy_kwargs.net_arch: {type: categorical, choices: [[64, 64], [128, 128], [256, 256]]}
  env.residual_bound: {type: float, low: 0.02, high: 0.1}         # N·m per joint at |a| = 1
objective:
  # The tracking RMS (mean over the 3 joints, rad) of the final model on the held-out plants.
  # Not the return: its action penalty is in units of residual_bound, so returns of trials
  # with different bounds do not compare.
  metric: final.tracking_rms_rad
  direction: minimize
sampler: {name: tpe, seed: 0, n_startup_trials: 8}
vary_seed: false   # every trial trains with seed 0: the trials differ only in the searched keys
