site_name: ltlsafe
site_description: Safety-constrained reinforcement learning with LTL, verified by probabilistic model checking
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
# The home page is the README and the benchmarks page is BENCHMARKS.md, both generated at
# build time (their links rewritten for the site), so each text lives in one file.
hooks:
  - tools/mkdocs_hooks.py
nav:
  - Home: index.md
  - Guide:
      - The specification language: logic.md
      - The built-in environments: envs.md
      - The Nuclear Plant and its model: nuclear.md
      - Your own environment: own_env.md
      - Verification: verify.md
      - Continuous control (HalfCheetah): continuous.md
      - Shields and the product chain: shields.md
      - Sweeps and the report: report.md
  - Reference:
      - Contracts between modules: contracts.md
      - Design notes and pitfalls: design.md
      - Benchmarks: benchmarks.md
  - API:
      - ltlsafe.logic: api/logic.md
      - ltlsafe.safety: api/safety.md
      - ltlsafe.envs: api/envs.md
      - ltlsafe.train, ltlsafe.config: api/train.md
      - ltlsafe.rollout, ltlsafe.mdp: api/rollout.md
      - ltlsafe.verify: api/verify.md
      - ltlsafe.stats and errors: api/core.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
