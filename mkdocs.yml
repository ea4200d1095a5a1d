site_name: hmenv
site_description: >-
  Inverse design of hard-magnetic soft beams: a fast 3-D Kirchhoff rod model, a Gymnasium
  environment and search agents.
repo_name: hmenv
docs_dir: docs
site_dir: build/site  # build/ is ignored by git
strict: true
extra_css:
  - stylesheets/extra.css
exclude_docs: |
  _griffe/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      accent: deep orange

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/_griffe/roles.py:ReSTRoles
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            docstring_section_style: list
            show_root_heading: false
            show_root_toc_entry: false
            show_source: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true

nav:
  - Home: index.md
  - Tutorials:
      - Your first design: tutorials/first-design.md
      - Your own agent: tutorials/own-agent.md
      - The env with stable-baselines3: tutorials/stable-baselines3.md
      - A robot: tutorials/robot.md
      - Your own problem: tutorials/own-problem.md
      - Design in one pass: tutorials/one-pass.md
  - How-to guides:
      - Fabricate a design: how-to/fabrication.md
      - Benchmark agents: how-to/benchmarking.md
      - Run sweeps on Ray: how-to/ray.md
      - Record in Rerun: how-to/rerun.md
      - The hmenv command: how-to/cli.md
  - Task files: taskfile.md
  - Background:
      - The forward model: model.md
      - Agents and their results: agents.md
      - Validation: validation.md
      - Speed: speed.md
  - API reference:
      - api/index.md
      - Core:
          - hmenv: api/hmenv.md
          - hmenv.tasks: api/hmenv.tasks.md
          - hmenv.spaces: api/hmenv.spaces.md
          - hmenv.targets: api/hmenv.targets.md
          - hmenv.taskfile: api/hmenv.taskfile.md
          - hmenv.formula: api/hmenv.formula.md
          - hmenv.objective: api/hmenv.objective.md
          - hmenv.structure: api/hmenv.structure.md
          - hmenv.design: api/hmenv.design.md
          - hmenv.robots: api/hmenv.robots.md
      - Physics:
          - hmenv.physics: api/hmenv.physics.md
          - hmenv.physics.simulate: api/hmenv.physics.simulate.md
          - hmenv.physics.static: api/hmenv.physics.static.md
          - hmenv.physics.prepare: api/hmenv.physics.prepare.md
          - hmenv.physics.explicit: api/hmenv.physics.explicit.md
          - hmenv.physics.adjoint: api/hmenv.physics.adjoint.md
          - hmenv.physics.gap: api/hmenv.physics.gap.md
          - hmenv.physics.result: api/hmenv.physics.result.md
          - hmenv.physics.warmup: api/hmenv.physics.warmup.md
          - hmenv.physics.compilecache: api/hmenv.physics.compilecache.md
          - hmenv.physics.childlanes: api/hmenv.physics.childlanes.md
          - hmenv.physics.cachestamp: api/hmenv.physics.cachestamp.md
      - Agents and benchmarks:
          - hmenv.agents: api/hmenv.agents.md
          - hmenv.callbacks: api/hmenv.callbacks.md
          - hmenv.envs: api/hmenv.envs.md
          - hmenv.benchmark: api/hmenv.benchmark.md
          - hmenv.suites: api/hmenv.suites.md
          - hmenv.planted: api/hmenv.planted.md
      - Differentiable design:
          - hmenv.torch: api/hmenv.torch.md
          - hmenv.amortized: api/hmenv.amortized.md
      - Files, figures and data:
          - hmenv.designio: api/hmenv.designio.md
          - hmenv.atomic: api/hmenv.atomic.md
          - hmenv.folderlock: api/hmenv.folderlock.md
          - hmenv.fabrication: api/hmenv.fabrication.md
          - hmenv.makeable: api/hmenv.makeable.md
          - hmenv.robust: api/hmenv.robust.md
          - hmenv.rerun_log: api/hmenv.rerun_log.md
          - hmenv.plotting: api/hmenv.plotting.md
          - hmenv.measured: api/hmenv.measured.md
          - hmenv.materials: api/hmenv.materials.md
          - hmenv.paper: api/hmenv.paper.md
          - hmenv.validation: api/hmenv.validation.md
  - Changelog: changelog.md
