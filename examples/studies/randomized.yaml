# The built-in scenario randomized (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/randomized.yaml
# plays what `phantom-mmac evaluate --scenario randomized` plays less the shipped agents
# (--scenario adds them to the built-in one when the rl extra is installed).
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: randomized
  description: Monte Carlo over plants drawn as PhantomTrackingRandomized-v1 draws them (masses and
    inertias +-20 %, tip mass 35-65 g, payload 0-50 g, friction x0.5-2, and with probability 1/2 a
    payload step); the same seeds for every policy.
  env_id: PhantomTrackingRandomized-v1
  duration: 24.0
  n_seeds: 50
  seed_base: 10000
  period: 8.0
  event_time: null
  keep_traces: 0
  runs:
  - {label: pd, policy: pd}
  - label: computed_torque
    policy: computed_torque
    overrides:
      theta: [0.001491891, 0.0045750356249999995, -0.00027868750000000007, 0.004866848825, 0.0025060888250000007,
        0.0022836493750000002, 0.0891594603, 0.009629790300000024]
  - {label: cac, policy: cac}
  - {label: cac_ofb, policy: cac_ofb}
  - {label: mm_prerouted, policy: mm_prerouted}
  - {label: mm_prerouted_ofb, policy: mm_prerouted_ofb}
  - {label: mm_instant, policy: mm_instant}
  - {label: mm_instant_ofb, policy: mm_instant_ofb}
  - {label: mm_robust, policy: mm_robust}
  - {label: mm_robust_ofb, policy: mm_robust_ofb}
  - label: mm_instant gate=identified
    policy: mm_instant
    overrides: {gate: identified}
