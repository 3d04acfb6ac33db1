# The built-in scenario observer_epsilon (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/observer_epsilon.yaml
# plays what `phantom-mmac evaluate --scenario observer_epsilon` plays.
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: observer_epsilon
  description: 'CAOFB with eps from 0.03 to 0.06 (the paper: 0.05 works, 0.04 goes unbounded on the
    robot), with both observer discretisations, without and with a one-sample actuation delay.'
  env_id: PhantomTracking-v1
  duration: 24.0
  n_seeds: 1
  seed_base: 0
  period: 8.0
  event_time: null
  keep_traces: 1
  runs:
  - label: cac_ofb eps=0.03 euler delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.03, discretization: euler, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.035 euler delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.035, discretization: euler, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.04 euler delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.04, discretization: euler, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.045 euler delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.045, discretization: euler, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.05 euler delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.05, discretization: euler, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.06 euler delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.06, discretization: euler, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.03 euler delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.03, discretization: euler, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.035 euler delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.035, discretization: euler, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.04 euler delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.04, discretization: euler, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.045 euler delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.045, discretization: euler, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.05 euler delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.05, discretization: euler, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.06 euler delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.06, discretization: euler, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.03 exact delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.03, discretization: exact, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.035 exact delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.035, discretization: exact, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.04 exact delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.04, discretization: exact, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.045 exact delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.045, discretization: exact, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.05 exact delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.05, discretization: exact, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.06 exact delay=0
    policy: cac_ofb
    overrides: {epsilon: 0.06, discretization: exact, allow_unstable: true}
    env_options: {delay: 0}
  - label: cac_ofb eps=0.03 exact delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.03, discretization: exact, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.035 exact delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.035, discretization: exact, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.04 exact delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.04, discretization: exact, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.045 exact delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.045, discretization: exact, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.05 exact delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.05, discretization: exact, allow_unstable: true}
    env_options: {delay: 1}
  - label: cac_ofb eps=0.06 exact delay=1
    policy: cac_ofb
    overrides: {epsilon: 0.06, discretization: exact, allow_unstable: true}
    env_options: {delay: 1}
