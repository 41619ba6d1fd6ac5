# The jaxplan site: `make docs` builds it strictly (a warning is an error) into build/site;
# `make docs-serve` serves it. The tutorials are the notebooks of notebooks/, executed at build
# time in their small mode (docs/_ext/hooks.py); the API reference is generated from the
# docstrings (mkdocstrings), one section per public module (docs/_ext/api_pages.py).
site_name: jaxplan
site_description: "Batched grid path planning in JAX: weighted A*, artificial potential fields and their fusion"
site_dir: build/site
docs_dir: docs
strict: true

exclude_docs: |
  _ext/
  figures/*.md
  figures/*.py
  figures/*.pdf

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.tabs
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.suggest
    - toc.follow
    - toc.integrate
  palette:
    - scheme: default
      primary: indigo
      accent: indigo

hooks:
  - docs/_ext/hooks.py

plugins:
  - search
  - mkdocs-jupyter:
      include: ["tutorials/*.ipynb"]
      execute: !ENV [JAXPLAN_DOCS_EXECUTE, true]
      allow_errors: false
      kernel_name: python3
      include_source: true
      ignore_h1_titles: true
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/_ext/griffe_roles.py:SphinxRoles
            heading_level: 2
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            members_order: source
            group_by_category: false
            show_if_no_docstring: true
            show_submodules: false
            merge_init_into_class: false
            docstring_section_style: table
            show_bases: false
            show_labels: false

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - footnotes
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - Quickstart: tutorials/quickstart.ipynb
      - The paper step by step: tutorials/paper_step_by_step.ipynb
      - Your own map: tutorials/own_map.ipynb
      - Sweep analysis: tutorials/sweep_analysis.ipynb
      - Tuning the gains: tutorials/tuning.ipynb
      - Cost maps: tutorials/cost_maps.ipynb
  - How-to guides:
      - how-to/index.md
      - Plan on your own map: how-to/own-map.md
      - Plan on cost maps: how-to/cost-maps.md
      - Run, resume and analyse a sweep: how-to/sweeps.md
      - Sweeps on several processes and SLURM: how-to/distributed.md
      - Tune the gains and use them: how-to/tuning.md
      - Choose a backend: how-to/backends.md
      - Run on a GPU: how-to/gpu.md
      - Time a change with the benchmark scripts: how-to/benchmarks.md
  - Concepts:
      - concepts/index.md
      - Conventions: concepts/conventions.md
      - Status codes: concepts/status.md
      - Exactness: concepts/exactness.md
      - "Eq. 25: the fusion": concepts/fusion.md
      - The baselines: concepts/baselines.md
      - The JAX adaptation: concepts/jax-adaptation.md
      - Architecture: concepts/architecture.md
  - API reference:
      - api/index.md
      - jaxplan: api/jaxplan.md
      - jaxplan.grid: api/grid.md
      - jaxplan.search: api/search.md
      - jaxplan.path: api/path.md
      - jaxplan.apf: api/apf.md
      - jaxplan.hybrid: api/hybrid.md
      - jaxplan.metrics: api/metrics.md
      - jaxplan.baselines: api/baselines.md
      - jaxplan.maps: api/maps.md
      - jaxplan.planner: api/planner.md
      - jaxplan.sweep: api/sweep.md
      - jaxplan.tune: api/tune.md
      - jaxplan.presets: api/presets.md
      - jaxplan.plot: api/plot.md
      - jaxplan.backend: api/backend.md
      - jaxplan.native: api/native.md
      - jaxplan.cli: api/cli.md
  - Benchmarks:
      - benchmarks/index.md
      - "2026-12-25: tuning on cost maps": benchmarks/2026-12-25-tune-costs.md
      - "2026-12-25: the start-up of a later plan": benchmarks/2026-12-25-start-up.md
      - "2026-12-25: the fusion on cost maps": benchmarks/2026-12-25-cost-fusion.md
      - "2026-12-25: exact A* on cost maps": benchmarks/2026-12-25-cost-maps.md
      - "2026-12-25: sixteen-lane rollouts": benchmarks/2026-12-25-rollout-lanes.md
      - "2026-12-25: what the dynamic window costs": benchmarks/2026-12-25-dwa-speed.md
      - "2026-12-25: the baselines": benchmarks/2026-12-25-baselines.md
      - "2026-12-25: the layout's redesign, before and after": benchmarks/2026-12-25-redesign.md
      - "2026-12-25: the default test suite's time": benchmarks/2026-12-25-test-suite.md
      - "2026-12-25: the kernels fuzzed": benchmarks/2026-12-25-fuzz.md
      - "2026-12-25: floor plans, every planner": benchmarks/2026-12-25-floor-plans.md
      - "2026-12-25: bucket queues for the A* open list": benchmarks/2026-12-25-astar-queue.md
      - "2026-12-18: the A* open list": benchmarks/2026-12-18-astar-open-list.md
      - "2026-12-17: rollouts in AVX2 lanes": benchmarks/2026-12-17-simd-rollouts.md
      - "2026-12-17: every planner, the harness": benchmarks/2026-12-17-harness.md
      - "2026-12-17: the A* neighbourhood, masks, scratch": benchmarks/2026-12-17-astar-scratch.md
      - "2026-12-17: two A* lanes per thread": benchmarks/2026-12-17-astar-lanes.md
      - "2026-12-17: the A* expansion": benchmarks/2026-12-17-astar-expansion.md
      - "2026-12-17: the pre-rollout stage": benchmarks/2026-12-17-prestage.md
      - "2026-12-17: the rollout engine at scale": benchmarks/2026-12-17-engine-scale.md
      - "2026-12-17: large maps, memory": benchmarks/2026-12-17-big-maps.md
      - "2026-12-17: start-up, test suite": benchmarks/2026-12-17-start-up.md
      - "2026-12-17: tuning families, derived cap": benchmarks/2026-12-17-tuning-uncapped.md
      - "2026-12-17: tuning families, generalisation": benchmarks/2026-12-17-tuning-families.md
      - "2026-12-17: tuning methods, presets": benchmarks/2026-12-17-tuning-methods.md
      - "2026-12-17: backends bit for bit": benchmarks/2026-12-17-backends.md
      - "2026-12-17: the wheel": benchmarks/2026-12-17-wheel.md
      - "2026-12-16: native rollouts": benchmarks/2026-12-16-native-rollouts.md
      - "2026-12-15: tuning, claims, tests": benchmarks/2026-12-15-tuning-claims.md
      - "2026-12-15: native A*": benchmarks/2026-12-15-native-astar.md
      - "2026-12-15: rollout engine": benchmarks/2026-12-15-rollouts.md
      - "2026-12-14: search vs peers": benchmarks/2026-12-14-search.md
  - Findings: findings.md
  - Changelog: changelog.md
