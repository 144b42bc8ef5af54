site_name: rimp-arm
site_description: A MuJoCo testbed for decentralised adaptive control of hydraulic robot arms
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - content.code.copy
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Install and test: install.md
  - Commands:
      - run: commands/run.md
      - list, view, identify: commands/other.md
      - reproduce: commands/reproduce.md
      - sweep: commands/sweep.md
      - tune: commands/tune.md
      - judge: commands/judge.md
      - train: commands/train.md
  - What it finds: results.md
  - From Python: python.md
  - Metrics: metrics.md
  - Scenarios: scenarios.md
  - Controllers: controllers.md
  - Plants: plants.md
  - Environment: environment.md
  - Logs and viewers: logs.md
  - Layout: layout.md
  - Measurements: measurements.md
