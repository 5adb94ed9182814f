site_name: radar-ego-env
site_description: Doppler-radar ego-motion estimation in the loop of highway-env driving simulations
repo_name: radar-ego-env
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

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
              warnings: false
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started:
      - Install: install.md
      - Concepts: concepts.md
      - Command line: cli.md
  - User guide:
      - Environments and wrappers: environments.md
      - Multi-agent scenarios: multi_agent.md
      - Estimator: estimator.md
      - Radar model: radar.md
      - Recorded data: datasets.md
      - Controllers: controllers.md
      - Driving on radar odometry: driving.md
      - Trained agents: agents.md
      - The paper's study: paper.md
      - Accuracy: accuracy.md
      - Speed: speed.md
      - Limitations: limitations.md
  - API reference:
      - estimation: reference/estimation.md
      - radar: reference/radar.md
      - envs and wrappers: reference/envs.md
      - datasets: reference/datasets.md
      - evaluation: reference/evaluation.md
  - Development:
      - Developing and testing: development.md
      - Architecture: architecture.md
