# The built-in scenario conditions_slice (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/conditions_slice.yaml
# plays what `phantom-mmac evaluate --scenario conditions_slice` plays.
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: conditions_slice
  description: 'The part of the conditions map in the default run, on the nominal plant: paper; gate=identified
    1e-5; gamma=x10; step=+50 g; forgetting=1, step=+50 g. The full map: --scenario conditions_map.'
  env_id: PhantomTracking-v1
  duration: 24.0
  n_seeds: 1
  seed_base: 0
  period: 8.0
  event_time: 12.0
  keep_traces: 0
  runs:
  - {label: mm_instant | paper, policy: mm_instant}
  - {label: cac | paper, policy: cac}
  - label: mm_instant | gate=identified 1e-5
    policy: mm_instant
    overrides: {gate: identified}
  - label: mm_instant | gamma=x10
    policy: mm_instant
    overrides: {gamma: 5.0}
  - label: cac | gamma=x10
    policy: cac
    overrides: {gamma: 5.0}
  - label: mm_instant | step=+50 g
    policy: mm_instant
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: cac | step=+50 g
    policy: cac
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: mm_instant | forgetting=1, step=+50 g
    policy: mm_instant
    overrides: {forgetting: 1.0}
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - {label: mm_instant_ofb | paper, policy: mm_instant_ofb}
  - {label: cac_ofb | paper, policy: cac_ofb}
  - label: mm_instant_ofb | gate=identified 1e-5
    policy: mm_instant_ofb
    overrides: {gate: identified}
  - label: mm_instant_ofb | gamma=x10
    policy: mm_instant_ofb
    overrides: {gamma: 0.01}
  - label: cac_ofb | gamma=x10
    policy: cac_ofb
    overrides: {gamma: 0.01}
  - label: mm_instant_ofb | step=+50 g
    policy: mm_instant_ofb
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: cac_ofb | step=+50 g
    policy: cac_ofb
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: mm_instant_ofb | forgetting=1, step=+50 g
    policy: mm_instant_ofb
    overrides: {forgetting: 1.0}
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
