# The docs site: `make docs` serves it; tests/test_docs_site.py builds it with --strict, so a
# broken link, a missing page or a reference that does not resolve fails the tests.
site_name: phantom_mmac
site_description: >-
  Gymnasium testbed of the 3-DOF PHANToM Premium 1.5A with the multiple-model adaptive
  controllers of Islam et al.
docs_dir: docs
watch: [phantom_mmac, mkdocs_hooks.py]  # `mkdocs serve` rebuilds on a docstring's edit too
strict: true
hooks:
  - mkdocs_hooks.py  # links to repository files outside docs/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - mkdocs_hooks.py:SphinxRoles  # :func:`x` roles as cross-references
            # Prose docstrings; the few with sections use Google's (Args:, Returns:, Raises:).
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - The environment: environment.md
  - The robot model: model.md
  - Controllers: controllers.md
  - Your own policy:
      - A policy's contract: policy_contract.md
      - The Python API: python_api.md
      # tutorials/*.md and leaderboard.md: placeholders here, the pages come from their branches
      - "Tutorial: your own controller": tutorials/own_controller.md
      - "Tutorial: your own agent": tutorials/own_agent.md
      - The benchmark track: benchmark_track.md
      - The leaderboard: leaderboard.md
  - Evaluation:
      - The paper's claims: claims.md
      - The conditions map: conditions_map.md
      - Study files: studies.md
      - "Scaling out: clusters, sweeps": scaling.md
      - Failure behaviour: failure_behaviour.md
  - Learning:
      - Training RL agents: training.md
      - The switching task: switching_task.md
      - Sweeps: sweeps.md
  - Design:
      - Architecture: architecture.md
      - Decisions: decisions/index.md
      - Portable plant math: decisions/portable_math.md
      - Envs on SIMD lanes: decisions/lanes.md
      - Encoder-only observations: decisions/encoder_only.md
      - Spawned pool workers: decisions/spawn_pool.md
      - filelock for the run folder: decisions/filelock.md
      - Declared config schemas: decisions/pydantic_schemas.md
      - Paired statistics for verdicts: decisions/paired_statistics.md
  - Reference:
      - Environments: reference/envs.md
      - Policies: reference/policies.md
      - Evaluate API: reference/evaluate.md
      - Training: reference/train.md
