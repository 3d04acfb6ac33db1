# The built-in scenario paper_output_feedback (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/paper_output_feedback.yaml
# plays what `phantom-mmac evaluate --scenario paper_output_feedback` plays.
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: paper_output_feedback
  description: 'Figs. 5-7: the same experiment with the high-gain observer (H1 = 15, H2 = 5, eps =
    0.05) and Gamma = I in mN m units; CAOFB against Theorem 3 (mm_instant_ofb).'
  env_id: PhantomTracking-v1
  duration: 24.0
  n_seeds: 1
  seed_base: 0
  period: 8.0
  event_time: null
  keep_traces: 1
  runs:
  - {label: cac_ofb, policy: cac_ofb}
  - {label: mm_instant_ofb, policy: mm_instant_ofb}
  - {label: mm_prerouted_ofb, policy: mm_prerouted_ofb}
  - {label: mm_robust_ofb, policy: mm_robust_ofb}
