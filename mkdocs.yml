site_name: mr_suspension_env
site_description: >-
  Gymnasium benchmark: 3-DOF quarter car of an in-wheel-motor EV with a magneto-rheological
  semi-active damper
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
    - toc.follow

nav:
  - Home: index.md
  - The env: env.md
  - The four-corner car: full_car.md
  - Using the env: usage.md
  - Measured roads: roads.md
  - Results: results.md
  - Training: training.md
  - Evidence:
      - The generalist: generalist.md
      - PPO from scratch: ppo_from_scratch.md
      - The clairvoyant bound: oracle.md
      - Model-predictive control: mpc.md
      - Sim-to-real: sim_to_real.md
      - Production sensors: sensors.md
      - The Bouc-Wen damper: bouc_wen.md
      - Mutation testing: mutation.md
  - Model and numerics:
      - The model: model.md
      - Speed and numerics: speed.md
  - Architecture: architecture.md
  - Extending: extending.md
  - API reference: api.md
  - Changelog: changelog.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      # README.md and CHANGELOG.md are included from the repository root
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
