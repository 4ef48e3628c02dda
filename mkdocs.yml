site_name: sb3_tabq
site_description: Tabular Q-learning with fuzzy action assignment for Stable-Baselines3, and the Chaka-50 pitch-attitude environment
# the address the site is published at (change it where you publish elsewhere): 404.html,
# which can be served for any missing path, and the sitemap link from it absolutely; the
# other pages link each other relatively and work from any folder
site_url: https://sb3-tabq.readthedocs.io/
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
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: light mode
extra_css:
  - stylesheets/extra.css
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            filters: ["!^_"]
            show_if_no_docstring: false
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
# benchmarks/results/*.png are served as results/<name>.png (docs/hooks.py)
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Install: install.md
  - The main job: main.md
  - User guide:
      - TabularQ: guide/tabularq.md
      - "TabularQ: algorithm page": guide/tabularq_algorithm.md
      - Schedules: guide/schedules.md
      - Fuzzy action assignment: guide/faa.md
      - Callbacks and TensorBoard: guide/callbacks.md
      - Save, load, resume: guide/save_load.md
      - DiscretizeObservation: guide/wrapper.md
      - rl-zoo3: guide/rl_zoo.md
      - Experiment configuration: guide/experiments.md
  - Environment:
      - Reference: env/reference.md
      - The aircraft model: env/model.md
      - Conventions and deviations: env/deviations.md
      - PID and evaluation: env/evaluation.md
  - Studies:
      - Reproducing the paper: studies/reproduction.md
      - A formulation that tracks: studies/formulation.md
      - SAC baseline: studies/sac.md
      - Tuning: studies/tuning.md
      - Performance: studies/performance.md
  - API reference:
      - sb3_tabq: api/sb3_tabq.md
      - envs: api/envs.md
      - experiments: api/experiments.md
      - tuning: api/tuning.md
  - Architecture: architecture.md
  - Development: development.md
  - Changelog: changelog.md
