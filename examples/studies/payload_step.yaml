# The built-in scenario payload_step (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/payload_step.yaml
# plays what `phantom-mmac evaluate --scenario payload_step` plays.
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: payload_step
  description: A sudden tip payload of +50 g at t = 12 s (chosen so that joint 2 keeps torque headroom),
    all adaptive policies.
  env_id: PhantomTracking-v1
  reset_options:
    payload_schedule:
    - [12.0, 0.05]
  duration: 24.0
  n_seeds: 1
  seed_base: 0
  period: 8.0
  event_time: 12.0
  keep_traces: 1
  runs:
  - {label: cac, policy: cac}
  - {label: mm_instant, policy: mm_instant}
  - label: mm_instant gate=identified
    policy: mm_instant
    overrides: {gate: identified}
  - label: mm_instant forgetting=1/s
    policy: mm_instant
    overrides: {forgetting: 1.0}
  - {label: mm_prerouted, policy: mm_prerouted}
  - {label: cac_ofb, policy: cac_ofb}
  - {label: mm_instant_ofb, policy: mm_instant_ofb}
