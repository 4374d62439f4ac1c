# The documentation site: mkdocs-material, mkdocstrings (Python handler) and mkdocs-gen-files.
#   .venv/bin/pip install -e '.[docs]' && .venv/bin/mkdocs serve     # http://127.0.0.1:8000
# Chosen over Sphinx + furo: the pages are markdown already; `mkdocs build --strict` (run by
# tests/unit/test_docs.py) fails on a broken link or anchor, on an API name that no longer
# exists and on a page left out of the nav; and gen-files makes the generated reference pages
# (the CLI from argparse, scenario files from the pydantic schema) in memory, never in the tree.
site_name: formation-playground
site_description: See, teach and test decentralised formation control of quadrotor UAVs
docs_dir: docs
# site_dir stays at mkdocs' default (site/); the tests build into a temporary folder.

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - For lecturers: lecturers.md
  - The playground: playground.md
  - Scenario files:
      - Writing scenarios: scenarios.md
      - Field reference: reference/scenario-fields.md
  - Headless API: api.md
  - CLI reference: reference/cli.md
  - Checks in CI: checks.md
  - Communication: communication.md
  - Routes: routes.md
  - Study tools: study.md
  - Notebooks: notebooks.md
  - How it is built: architecture.md
  - Reliability and security: reliability.md
  - Performance: performance.md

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
  - pymdownx.highlight
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format

plugins:
  - search
  - gen-files:
      scripts:
        - scripts/docs_pages.py
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            # The docstrings are written reST-ish (``code``, :class:`Name`) and shown as written.
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]
