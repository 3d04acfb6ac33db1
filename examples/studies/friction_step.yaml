# The built-in scenario friction_step (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/friction_step.yaml
# plays what `phantom-mmac evaluate --scenario friction_step` plays.
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: friction_step
  description: 'A sudden friction change: viscous and Coulomb friction x3 at t = 12 s (friction is
    outside the controllers'' 8-parameter model), nominal plant, the adaptive policies of payload_step.'
  env_id: PhantomTracking-v1
  reset_options:
    friction_schedule:
    - [12.0, 3.0]
  duration: 24.0
  n_seeds: 1
  seed_base: 0
  period: 8.0
  event_time: 12.0
  keep_traces: 1
  runs:
  - {label: cac, policy: cac}
  - {label: mm_instant, policy: mm_instant}
  - {label: mm_prerouted, policy: mm_prerouted}
  - {label: cac_ofb, policy: cac_ofb}
  - {label: mm_instant_ofb, policy: mm_instant_ofb}
