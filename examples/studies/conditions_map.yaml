# The built-in scenarios conditions_map_nominal, conditions_map_randomized (phantom_mmac/evaluate/scenarios.py) as a study.
#     phantom-mmac evaluate --study examples/studies/conditions_map.yaml
# plays what `phantom-mmac evaluate --scenario conditions_map` plays.
# Written by `python -m phantom_mmac.evaluate.study examples/studies`: do not edit
# by hand (tests/test_study.py checks that it reads as the built-in definition).
# Every key, its type and default: docs/studies.md.

scenarios:
- name: conditions_map_nominal
  description: Theorem 2 against CAC and Theorem 3 against CAOFB (paired, same settings on both sides)
    over the choices the paper leaves open, one at a time around the paper's setting plus the slices
    gate x Gamma and forgetting x payload step (docs/conditions_map.md); the nominal plant.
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
  - label: mm_instant | gate=identified 1e-6
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0}
  - label: mm_instant | gate=identified 3e-6
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0}
  - label: mm_instant | gate=identified 1e-5
    policy: mm_instant
    overrides: {gate: identified}
  - label: mm_instant | prediction=paper
    policy: mm_instant
    overrides: {prediction_model: paper}
  - label: mm_instant | grid=21
    policy: mm_instant
    overrides: {grid_count: 21}
  - label: mm_instant | grid=41
    policy: mm_instant
    overrides: {grid_count: 41}
  - label: mm_instant | gamma=x0.1
    policy: mm_instant
    overrides: {gamma: 0.05}
  - label: cac | gamma=x0.1
    policy: cac
    overrides: {gamma: 0.05}
  - label: mm_instant | gamma=x10
    policy: mm_instant
    overrides: {gamma: 5.0}
  - label: cac | gamma=x10
    policy: cac
    overrides: {gamma: 5.0}
  - label: mm_instant | theta0=nominal/2
    policy: mm_instant
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: cac | theta0=nominal/2
    policy: cac
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: mm_instant | friction=off
    policy: mm_instant
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: cac | friction=off
    policy: cac
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: mm_instant | friction=x2
    policy: mm_instant
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: cac | friction=x2
    policy: cac
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: mm_instant | delay=1
    policy: mm_instant
    env_options: {delay: 1}
  - label: cac | delay=1
    policy: cac
    env_options: {delay: 1}
  - label: mm_instant | forgetting=0.1
    policy: mm_instant
    overrides: {forgetting: 0.1}
  - label: mm_instant | forgetting=0.3
    policy: mm_instant
    overrides: {forgetting: 0.3}
  - label: mm_instant | forgetting=1
    policy: mm_instant
    overrides: {forgetting: 1.0}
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
  - label: mm_instant | gate=identified 1e-6, gamma=x0.1
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 0.05}
  - label: mm_instant | gate=identified 1e-6, gamma=x10
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 5.0}
  - label: mm_instant | gate=identified 3e-6, gamma=x0.1
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 0.05}
  - label: mm_instant | gate=identified 3e-6, gamma=x10
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 5.0}
  - label: mm_instant | gate=identified 1e-5, gamma=x0.1
    policy: mm_instant
    overrides: {gate: identified, gamma: 0.05}
  - label: mm_instant | gate=identified 1e-5, gamma=x10
    policy: mm_instant
    overrides: {gate: identified, gamma: 5.0}
  - label: mm_instant | forgetting=0.1, step=+50 g
    policy: mm_instant
    overrides: {forgetting: 0.1}
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: mm_instant | forgetting=0.3, step=+50 g
    policy: mm_instant
    overrides: {forgetting: 0.3}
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
  - label: mm_instant_ofb | gate=identified 1e-6
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0}
  - label: mm_instant_ofb | gate=identified 3e-6
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0}
  - label: mm_instant_ofb | gate=identified 1e-5
    policy: mm_instant_ofb
    overrides: {gate: identified}
  - label: mm_instant_ofb | prediction=paper
    policy: mm_instant_ofb
    overrides: {prediction_model: paper}
  - label: mm_instant_ofb | grid=21
    policy: mm_instant_ofb
    overrides: {grid_count: 21}
  - label: mm_instant_ofb | grid=41
    policy: mm_instant_ofb
    overrides: {grid_count: 41}
  - label: mm_instant_ofb | gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gamma: 0.0001}
  - label: cac_ofb | gamma=x0.1
    policy: cac_ofb
    overrides: {gamma: 0.0001}
  - label: mm_instant_ofb | gamma=x10
    policy: mm_instant_ofb
    overrides: {gamma: 0.01}
  - label: cac_ofb | gamma=x10
    policy: cac_ofb
    overrides: {gamma: 0.01}
  - label: mm_instant_ofb | theta0=nominal/2
    policy: mm_instant_ofb
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: cac_ofb | theta0=nominal/2
    policy: cac_ofb
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: mm_instant_ofb | friction=off
    policy: mm_instant_ofb
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: cac_ofb | friction=off
    policy: cac_ofb
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: mm_instant_ofb | friction=x2
    policy: mm_instant_ofb
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: cac_ofb | friction=x2
    policy: cac_ofb
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: mm_instant_ofb | delay=1
    policy: mm_instant_ofb
    env_options: {delay: 1}
  - label: cac_ofb | delay=1
    policy: cac_ofb
    env_options: {delay: 1}
  - label: mm_instant_ofb | forgetting=0.1
    policy: mm_instant_ofb
    overrides: {forgetting: 0.1}
  - label: mm_instant_ofb | forgetting=0.3
    policy: mm_instant_ofb
    overrides: {forgetting: 0.3}
  - label: mm_instant_ofb | forgetting=1
    policy: mm_instant_ofb
    overrides: {forgetting: 1.0}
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
  - label: mm_instant_ofb | gate=identified 1e-6, gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 0.0001}
  - label: mm_instant_ofb | gate=identified 1e-6, gamma=x10
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 0.01}
  - label: mm_instant_ofb | gate=identified 3e-6, gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 0.0001}
  - label: mm_instant_ofb | gate=identified 3e-6, gamma=x10
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 0.01}
  - label: mm_instant_ofb | gate=identified 1e-5, gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gate: identified, gamma: 0.0001}
  - label: mm_instant_ofb | gate=identified 1e-5, gamma=x10
    policy: mm_instant_ofb
    overrides: {gate: identified, gamma: 0.01}
  - label: mm_instant_ofb | forgetting=0.1, step=+50 g
    policy: mm_instant_ofb
    overrides: {forgetting: 0.1}
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: mm_instant_ofb | forgetting=0.3, step=+50 g
    policy: mm_instant_ofb
    overrides: {forgetting: 0.3}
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
- name: conditions_map_randomized
  description: Theorem 2 against CAC and Theorem 3 against CAOFB (paired, same settings on both sides)
    over the choices the paper leaves open, one at a time around the paper's setting plus the slices
    gate x Gamma and forgetting x payload step (docs/conditions_map.md); 20 plants drawn as PhantomTrackingRandomized-v1
    draws them, without its random payload step (the map's payload step is a choice of its own), seeds
    of their own.
  env_id: PhantomTrackingRandomized-v1
  reset_options:
    payload_schedule: []
  duration: 24.0
  n_seeds: 20
  seed_base: 20000
  period: 8.0
  event_time: 12.0
  keep_traces: 0
  runs:
  - {label: mm_instant | paper, policy: mm_instant}
  - {label: cac | paper, policy: cac}
  - label: mm_instant | gate=identified 1e-6
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0}
  - label: mm_instant | gate=identified 3e-6
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0}
  - label: mm_instant | gate=identified 1e-5
    policy: mm_instant
    overrides: {gate: identified}
  - label: mm_instant | prediction=paper
    policy: mm_instant
    overrides: {prediction_model: paper}
  - label: mm_instant | grid=21
    policy: mm_instant
    overrides: {grid_count: 21}
  - label: mm_instant | grid=41
    policy: mm_instant
    overrides: {grid_count: 41}
  - label: mm_instant | gamma=x0.1
    policy: mm_instant
    overrides: {gamma: 0.05}
  - label: cac | gamma=x0.1
    policy: cac
    overrides: {gamma: 0.05}
  - label: mm_instant | gamma=x10
    policy: mm_instant
    overrides: {gamma: 5.0}
  - label: cac | gamma=x10
    policy: cac
    overrides: {gamma: 5.0}
  - label: mm_instant | theta0=nominal/2
    policy: mm_instant
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: cac | theta0=nominal/2
    policy: cac
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: mm_instant | friction=off
    policy: mm_instant
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: cac | friction=off
    policy: cac
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: mm_instant | friction=x2
    policy: mm_instant
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: cac | friction=x2
    policy: cac
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: mm_instant | delay=1
    policy: mm_instant
    env_options: {delay: 1}
  - label: cac | delay=1
    policy: cac
    env_options: {delay: 1}
  - label: mm_instant | forgetting=0.1
    policy: mm_instant
    overrides: {forgetting: 0.1}
  - label: mm_instant | forgetting=0.3
    policy: mm_instant
    overrides: {forgetting: 0.3}
  - label: mm_instant | forgetting=1
    policy: mm_instant
    overrides: {forgetting: 1.0}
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
  - label: mm_instant | gate=identified 1e-6, gamma=x0.1
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 0.05}
  - label: mm_instant | gate=identified 1e-6, gamma=x10
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 5.0}
  - label: mm_instant | gate=identified 3e-6, gamma=x0.1
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 0.05}
  - label: mm_instant | gate=identified 3e-6, gamma=x10
    policy: mm_instant
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 5.0}
  - label: mm_instant | gate=identified 1e-5, gamma=x0.1
    policy: mm_instant
    overrides: {gate: identified, gamma: 0.05}
  - label: mm_instant | gate=identified 1e-5, gamma=x10
    policy: mm_instant
    overrides: {gate: identified, gamma: 5.0}
  - label: mm_instant | forgetting=0.1, step=+50 g
    policy: mm_instant
    overrides: {forgetting: 0.1}
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: mm_instant | forgetting=0.3, step=+50 g
    policy: mm_instant
    overrides: {forgetting: 0.3}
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
  - label: mm_instant_ofb | gate=identified 1e-6
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0}
  - label: mm_instant_ofb | gate=identified 3e-6
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0}
  - label: mm_instant_ofb | gate=identified 1e-5
    policy: mm_instant_ofb
    overrides: {gate: identified}
  - label: mm_instant_ofb | prediction=paper
    policy: mm_instant_ofb
    overrides: {prediction_model: paper}
  - label: mm_instant_ofb | grid=21
    policy: mm_instant_ofb
    overrides: {grid_count: 21}
  - label: mm_instant_ofb | grid=41
    policy: mm_instant_ofb
    overrides: {grid_count: 41}
  - label: mm_instant_ofb | gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gamma: 0.0001}
  - label: cac_ofb | gamma=x0.1
    policy: cac_ofb
    overrides: {gamma: 0.0001}
  - label: mm_instant_ofb | gamma=x10
    policy: mm_instant_ofb
    overrides: {gamma: 0.01}
  - label: cac_ofb | gamma=x10
    policy: cac_ofb
    overrides: {gamma: 0.01}
  - label: mm_instant_ofb | theta0=nominal/2
    policy: mm_instant_ofb
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: cac_ofb | theta0=nominal/2
    policy: cac_ofb
    overrides:
      theta0: [0.0007459455, 0.0022875178124999998, -0.00013934375000000004, 0.0024334244125, 0.0012530444125000003,
        0.0011418246875000001, 0.04457973015, 0.004814895150000012]
  - label: mm_instant_ofb | friction=off
    policy: mm_instant_ofb
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: cac_ofb | friction=off
    policy: cac_ofb
    env_options:
      friction_schedule:
      - [0.0, 0.0]
  - label: mm_instant_ofb | friction=x2
    policy: mm_instant_ofb
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: cac_ofb | friction=x2
    policy: cac_ofb
    env_options:
      friction_schedule:
      - [0.0, 2.0]
  - label: mm_instant_ofb | delay=1
    policy: mm_instant_ofb
    env_options: {delay: 1}
  - label: cac_ofb | delay=1
    policy: cac_ofb
    env_options: {delay: 1}
  - label: mm_instant_ofb | forgetting=0.1
    policy: mm_instant_ofb
    overrides: {forgetting: 0.1}
  - label: mm_instant_ofb | forgetting=0.3
    policy: mm_instant_ofb
    overrides: {forgetting: 0.3}
  - label: mm_instant_ofb | forgetting=1
    policy: mm_instant_ofb
    overrides: {forgetting: 1.0}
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
  - label: mm_instant_ofb | gate=identified 1e-6, gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 0.0001}
  - label: mm_instant_ofb | gate=identified 1e-6, gamma=x10
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 1.0e-06, excitation_floor: 0.0, gamma: 0.01}
  - label: mm_instant_ofb | gate=identified 3e-6, gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 0.0001}
  - label: mm_instant_ofb | gate=identified 3e-6, gamma=x10
    policy: mm_instant_ofb
    overrides: {gate: identified, excitation_threshold: 3.0e-06, excitation_floor: 0.0, gamma: 0.01}
  - label: mm_instant_ofb | gate=identified 1e-5, gamma=x0.1
    policy: mm_instant_ofb
    overrides: {gate: identified, gamma: 0.0001}
  - label: mm_instant_ofb | gate=identified 1e-5, gamma=x10
    policy: mm_instant_ofb
    overrides: {gate: identified, gamma: 0.01}
  - label: mm_instant_ofb | forgetting=0.1, step=+50 g
    policy: mm_instant_ofb
    overrides: {forgetting: 0.1}
    env_options:
      payload: 0.0
      payload_schedule:
      - [12.0, 0.05]
  - label: mm_instant_ofb | forgetting=0.3, step=+50 g
    policy: mm_instant_ofb
    overrides: {forgetting: 0.3}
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
