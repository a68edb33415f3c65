site_name: haptwin
site_description: Haptic-guided teleoperation of a Franka arm with an identical twin master
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            docstring_style: google
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
exclude_docs: |
  hooks.py
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Console tour: console-tour.md
  - Running a study: running-a-study.md
  - How far to trust the simulated study: simulated-study.md
  - Study records: study-records.md
  - "Studies: database, recording, analysis": studies.md
  - The lab:
      - Lab set-up: lab-setup.md
      - Lab safety checklist: lab-safety.md
      - Real arms: real-arms.md
      - Two hosts: two-hosts.md
      - Link security: link-security.md
  - Reference:
      - Configuration: configuration.md
      - REST API: rest-api.md
      - The stream and the e-stop: stream-and-estop.md
      - Input validation: input-validation.md
      - Security: security.md
  - Inside haptwin:
      - Architecture: architecture.md
      - The simulation and the coupling: simulation.md
      - The control process: control-process.md
      - Tests and benchmarks: tests.md
