# The documentation site. Build it from a checkout with
#   pip install ".[docs]" && mkdocs build --strict
# (warnings are errors, broken links and anchors included); `mkdocs serve` serves it live.
site_name: vlmnav
site_description: A vision-language model as the high-level planner of a robot in an unknown building
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _ext/
  images/*.py

validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  font: false  # no web fonts: the site reads offline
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
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/_ext/griffe_rst.py:RstToMarkdown
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true

hooks:
  - docs/_ext/hooks.py

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - How it works: how-it-works.md
  - Use it from a robot: robot.md
  - Maps and inputs:
      - maps.md
      - Bundled maps: bundled-maps.md
  - VLM backends: vlm.md
  - Configuration: configuration.md
  - Simulator: simulator.md
  - Benchmarks: benchmarks.md
  - Offline scorer: offline-scorer.md
  - Learned scorer: learned-scorer.md
  - Results: results.md
  - Command line: cli.md
  - API reference:
      - reference/index.md
      - Planner and Decision: reference/planner.md
      - Navigation policy: reference/navigation.md
      - Settings: reference/settings.md
      - Maps: reference/maps.md
      - Candidates: reference/candidates.md
      - Scorers: reference/scorers.md
      - Rendering: reference/render.md
      - Simulator: reference/sim.md
      - Benchmarks: reference/bench.md
      - Training: reference/training.md
      - ROS 2: reference/ros.md
  - Research scripts: research.md
  - Changelog: changelog.md
