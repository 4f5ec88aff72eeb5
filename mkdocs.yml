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
  nav:
    omitted_files: info
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    scheme: default
  font: false  # no web fonts: the site reads offline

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

nav:
  - Home: index.md
  - API reference:
      - reference/index.md
      - Planner and Decision: reference/planner.md
      - Settings: reference/settings.md
      - Maps: reference/maps.md
      - Candidates: reference/candidates.md
      - Scorers: reference/scorers.md
      - Rendering: reference/render.md
      - Simulator: reference/sim.md
      - Benchmarks: reference/bench.md

hooks:
  - docs/_ext/hooks.py
