# The documentation site: `pip install -e ".[docs]"`, then `mkdocs build --strict` (or `mkdocs serve`).
# Warnings fail the strict build: a renamed function breaks the docs build, not the reader.
site_name: lyapcert
site_description: Lyapunov certificates for stable dynamical systems learned from demonstrations.
docs_dir: docs
# docs/hooks/ holds the build's own code, not pages
exclude_docs: |
  hooks/
# every link and anchor is checked: a broken one fails the strict build
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
watch:
  - lyapcert
  - notebooks

theme:
  name: material
  # no web fonts: the site must read offline (the fonts would come from Google at view time)
  font: false
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    scheme: default

extra_css:
  - assets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

hooks:
  # the command-line reference, from lyapcert's argparse parsers at build time
  - docs/hooks/cli_reference.py
  # each energy family's declared properties, capabilities and options, from the registry
  - docs/hooks/energy_facts.py
  # the declared options of audit, certify, the sublevel sets, certify_global and export_model
  - docs/hooks/option_tables.py
  # notebooks/*.ipynb (where pytest runs them) as pages, with their committed outputs
  - docs/hooks/notebooks.py
  # API entries for functions that share their module's name (lyapcert.verify.audit, ...)
  - docs/hooks/api_pages.py

plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      ignore_h1_titles: true
      include: ["*.ipynb"]
      ignore: ["*.md", "*.py"]
      include_source: false
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/hooks/griffe_lyapcert.py:LyapcertDocstrings
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_if_no_docstring: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Energy families:
      - energies/index.md
      - QF: energies/qf.md
      - WSAQF: energies/wsaqf.md
      - SOS: energies/sos.md
      - ICNN: energies/icnn.md
      - NEUM: energies/neum.md
      - REF: energies/ref.md
  - Fitting: fitting.md
  - Your data: data.md
  - Verification:
      - verification/index.md
      - Audit (falsification): verification/audit.md
      - Certify (proof on a box): verification/certify.md
      - Global proof: verification/global.md
      - Regions of attraction: verification/regions-of-attraction.md
      - Certificates for a given system: verification/fit-certificate.md
      - Given systems (the peers' benchmarks): verification/given-systems.md
      - Export (C, ONNX, CasADi): verification/export.md
  - Command line: cli.md
  - Benchmarks and results:
      - benchmarks/index.md
      - Tables I-III and audits: benchmarks/tables.md
      - Speed: benchmarks/speed.md
      - Proofs against dimension: benchmarks/dimension.md
      - Why the defaults: benchmarks/defaults.md
  - Departures from the paper: paper.md
  - Notebooks:
      - notebooks/index.md
      - Quick start: notebooks/00_quickstart.ipynb
      - Certificate audit: notebooks/01_certificate_audit.ipynb
      - Radial contradiction: notebooks/02_radial_contradiction.ipynb
      - Energy comparison: notebooks/03_energy_comparison.ipynb
      - A given system end to end: notebooks/04_given_system.ipynb
  - Development: development.md
  - API reference:
      - api/index.md
      - lyapcert: api/lyapcert.md
      - lyapcert.data: api/data.md
      - lyapcert.datasets: api/datasets.md
      - lyapcert.run: api/run.md
      - lyapcert.energies: api/energies.md
      - lyapcert.fit: api/fit.md
      - lyapcert.verify: api/verify.md
      - lyapcert.verify.interval: api/interval.md
      - lyapcert.analysis: api/analysis.md
      - lyapcert.export: api/export.md
      - lyapcert.bench: api/bench.md
      - lyapcert.plotting: api/plotting.md
      - lyapcert.errors: api/errors.md
