# The documentation site: `pip install -e ".[docs]" && mkdocs build --strict` (in .ci/run),
# or `mkdocs serve` while writing. README.md is the front page on GitHub; docs/ is the rest.
site_name: quadmimic
site_description: Benchmark and experiment suite for motion-imitation RL on the Unitree A1
docs_dir: docs
site_dir: site
strict: true
# The hooks are build code, not pages.
exclude_docs: |
  hooks/
# The sample reports and the zoo's model cards are pages of the site, reached by links
# rather than the nav.
not_in_nav: |
  /examples/
  /zoo/
hooks:
  # The CLI reference, generated from benchmark/cli.py's argparse parsers at build time.
  - docs/hooks/cli_reference.py
  # reports/examples/ (the checked-in sample reports and their figures) served as examples/.
  - docs/hooks/examples.py
  # assets/policies/*/MODEL_CARD.md (the zoo's model cards) served as zoo/<name>.md.
  - docs/hooks/zoo_cards.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Switch to dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Switch to light mode
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Install: install.md
  - Concepts: concepts.md
  - Datasets and importers: datasets.md
  - Training, evaluation, export: training.md
  - Experiments and the findings preset: experiments.md
  - Reports: reports.md
  - Sweeps: sweeps.md
  - Backends and the device path: backends.md
  - Reliability: reliability.md
  - Results: results.md
  - Model zoo and demo: zoo.md
  - CLI reference: cli.md
