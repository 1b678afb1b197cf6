site_name: mjquad
site_description: MuJoCo testbed for quadcopter fleets under networked, delayed consensus control
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
hooks:
  - docs/hooks.py
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
exclude_docs: |
  hooks.py
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Your own controller: tutorials/own-controller.md
      - A sweep on a Dask cluster: tutorials/dask-sweep.md
      - A realistic fleet: tutorials/realistic-fleet.md
      - A learning environment: tutorials/learning.md
  - Guide:
      - Python: python.md
      - Commands: commands.md
      - The thesis, reproduced: thesis.md
      - "Reproduction report (mjquad reproduce)": report/report.md
      - "Robustness maps report (mjquad map --report)": report/robustness-maps.md
      - Real vehicles: vehicles.md
      - Faults, switching graphs, radio range: faults.md
      - Formations and collision avoidance: formations.md
      - The thesis's future work: future-work.md
      - Sweeps and robustness maps: sweeps.md
      - Speed: speed.md
      - Architecture: architecture.md
  - Gallery: gallery.md
  - Reference:
      - Commands and files: cli.md
      - Scenario keys: reference/keys.md
      - Python API: reference/api.md
