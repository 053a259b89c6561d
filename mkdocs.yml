# The documentation site: `pip install -e '.[docs]' && mkdocs build --strict` (CI builds it in strict mode:
# a broken link, a missing reference or a notebook that fails is an error).
site_name: latency_model
site_description: Discrete-event model of a rotor state feedback data system and its emergent estimator delay
repo_name: latency_model
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.suggest
  palette:
    - scheme: default

extra_css:
  - stylesheets/extra.css

exclude_docs: |
  _hooks/

hooks:
  - docs/_hooks/reference.py
  # the notebooks, executed once into build/notebooks/ (docs/notebooks links there) and shared with the tests
  - docs/_hooks/notebooks.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: false
            separate_signature: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false  # executed by docs/_hooks/notebooks.py before the build
      allow_errors: false
      include_source: true
      kernel_name: python3

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Guides:
      - Run the paper rig: guides/paper-rig.md
      - A budget study: guides/budget.md
      - Sweeps: guides/sweeps.md
      - Sweeps at scale: guides/sweeps-at-scale.md
      - A what-if rotor: guides/what-if-rotor.md
      - The delay for a control designer: guides/delay.md
      - A failure study: guides/failure-study.md
      - The closed loop: guides/closed-loop.md
      - Simulation export (FMU): guides/simulation-export.md
      - Control frame rate: guides/frame-rate.md
      - Writing a scenario: guides/writing-a-scenario.md
      - Adding a fault kind: guides/adding-a-fault-kind.md
  - Reference:
      - Scenario: reference/scenario.md
      - Command line: reference/cli.md
      - Outputs: reference/outputs.md
      - API: reference/api.md
  - Notebooks:
      - The sample cycle: notebooks/01_sample_cycle.ipynb
      - Reproducing the paper: notebooks/02_paper_reproduction.ipynb
      - The delay table: notebooks/03_delay_table.ipynb
      - The full rotor: notebooks/04_full_rotor.ipynb
      - Budget studies: notebooks/05_budget_studies.ipynb
      - Faults: notebooks/06_faults.ipynb
      - The closed loop: notebooks/07_closed_loop.ipynb
      - Simulation export: notebooks/08_simulation_export.ipynb
  - About the model:
      - Where the model departs from the paper: departures.md
      - Delay accuracy: delay-accuracy.md
      - Performance: performance.md
      - Reliability: reliability.md
      - Design: design.md
