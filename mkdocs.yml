# The documentation site: `make docs` builds it into site/ with warnings as errors
# (`mkdocs build --strict`); `mkdocs serve` previews it. Offline-safe: no fonts or CDN.
site_name: battery-adv-env
site_description: Adversarial forecasts against model-based battery control
repo_name: battery-adv-env
docs_dir: docs
site_dir: site
strict: true
validation:
  anchors: warn
# The generators are build-time scripts, not pages; readme_section.md is the README's fragment.
exclude_docs: |
  _gen/
  results/readme_section.md

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true

plugins:
  - search
  - gen-files:
      scripts:
        - docs/_gen/gen_index.py
        - docs/_gen/gen_reference.py
        - docs/_gen/gen_cli.py
        - docs/_gen/gen_results.py
        - docs/_gen/gen_gallery.py
  - literate-nav:
      nav_file: SUMMARY.md
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/_gen/griffe_examples.py:ExampleSections
            docstring_style: google
            # The docstrings name several parameters in one entry ("u_min, u_max: ...") and
            # give types in the signature only.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Guides:
      - System and data: guide/system.md
      - Control: guide/control.md
      - Attacks: guide/attacks.md
      - Defenses: guide/defenses.md
      - Envs and wrappers: guide/envs.md
      - Evaluation: guide/evaluation.md
      - Studies: guide/studies.md
      - Agents (RL): guide/agents.md
      - Benchmarks: guide/bench.md
      - Command line: guide/cli.md
  - Examples: gallery/
  - Results: results/
  - API reference: reference/
