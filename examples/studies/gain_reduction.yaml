# The built-in scenario gain_reduction (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/gain_reduction.yaml
# plays what `phantom-mmac evaluate --scenario gain_reduction` plays.
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: gain_reduction
  description: 'The claim that switching needs smaller gains: CAC at the paper''s Gamma against mm_instant
    at Gamma/10 and Gamma/100, and both with K_P, K_D halved.'
  env_id: PhantomTracking-v1
  duration: 24.0
  n_seeds: 1
  seed_base: 0
  period: 8.0
  event_time: null
  keep_traces: 1
  runs:
  - {label: cac Gamma, policy: cac}
  - label: cac Gamma/10
    policy: cac
    overrides: {gamma: 0.05}
  - label: mm_instant Gamma/10
    policy: mm_instant
    overrides: {gamma: 0.05}
  - label: mm_instant Gamma/100
    policy: mm_instant
    overrides: {gamma: 0.005}
  - label: cac Kp,Kd/2
    policy: cac
    overrides:
      kp: [0.375, 0.6, 0.6]
      kd: [0.25, 0.4, 0.4]
  - label: mm_instant Kp,Kd/2 Gamma/10
    policy: mm_instant
    overrides:
      gamma: 0.05
      kp: [0.375, 0.6, 0.6]
      kd: [0.25, 0.4, 0.4]
