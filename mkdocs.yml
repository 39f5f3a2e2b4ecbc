site_name: taichi-fibre
site_description: Virtual tensile tests of natural fibres with the discrete element method, on Taichi
docs_dir: docs
site_dir: site
theme:
  name: material
  features: [navigation.sections, navigation.indexes, content.code.copy]
exclude_docs: |
  *.py
  gallery/manifest.json
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            heading_level: 3
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
validation:
  omitted_files: info  # the gallery's pages: linked from its index
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Guide:
      - Commands and files: guide/commands.md
      - Scenario files: guide/scenarios.md
      - Figures: guide/figures.md
      - Kernel cache and start-up: guide/kernel-cache.md
  - How-to:
      - Calibrate to your lab data: howto/calibrate.md
      - Sweeps: howto/sweeps.md
      - Reproduce the paper: howto/reproduce.md
      - Populations and Table 1: howto/populations.md
      - Crimp, bundles and diameter profiles: howto/crimp-bundles.md
      - Crossing fibres and the capstan test: howto/contacts.md
      - Beams and cyclic tests: howto/beams.md
      - ParaView, OVITO and ASE: howto/visualise.md
      - Dask on a cluster: howto/dask.md
      - Checkpoints, interruptions and your files: howto/reliability.md
  - Theory:
      - The model: theory/model.md
      - The quasi-static scheme: theory/quasi-static.md
      - Twisted yarns: theory/yarns.md
  - Reference:
      - Scenario fields: reference/scenario.md
      - Commands: reference/commands.md
      - Result keys: reference/results.md
      - Python API: reference/api.md
      - Python API by example: reference/python.md
      - Exit codes: reference/exit-codes.md
  - Gallery: gallery/index.md
  - Benchmarks: benchmarks.md
  - Contributing:
      - Contributing: contributing.md
      - Architecture: architecture.md
