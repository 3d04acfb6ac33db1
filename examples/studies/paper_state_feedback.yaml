# The built-in scenario paper_state_feedback (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/paper_state_feedback.yaml
# plays what `phantom-mmac evaluate --scenario paper_state_feedback` plays less the shipped agents
# (--scenario adds them to the built-in one when the rl extra is installed).
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: paper_state_feedback
  description: 'Figs. 2-4: filtered square wave on all joints, nominal plant, theta_hat(0) = 0, paper
    gains, backward-difference velocity; CAC against Theorem 2 (mm_instant), with PD and computed
    torque (true nominal theta) as lower and upper references, and Algorithm 1.'
  env_id: PhantomTracking-v1
  duration: 24.0
  n_seeds: 1
  seed_base: 0
  period: 8.0
  event_time: null
  keep_traces: 1
  runs:
  - {label: pd, policy: pd}
  - label: computed_torque
    policy: computed_torque
    overrides:
      theta: [0.001491891, 0.0045750356249999995, -0.00027868750000000007, 0.004866848825, 0.0025060888250000007,
        0.0022836493750000002, 0.0891594603, 0.009629790300000024]
  - {label: cac, policy: cac}
  - {label: mm_instant, policy: mm_instant}
  - label: mm_instant gate=identified
    policy: mm_instant
    overrides: {gate: identified}
  - {label: mm_prerouted, policy: mm_prerouted}
  - {label: mm_robust, policy: mm_robust}
