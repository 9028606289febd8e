site_name: lfdtui
site_description: A terminal study runner for explainable learning from demonstration
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Guide:
      - Running sessions: guide/sessions.md
      - Writing a study file: guide/study-file.md
      - Maps: guide/maps.md
      - Piloting with simulated participants: guide/piloting.md
      - Power analysis: guide/power.md
      - Deployment (SSH, browser, Prolific): guide/deployment.md
      - Watching sessions: guide/monitor.md
      - Analysis and its outputs: guide/analysis.md
  - Reference:
      - Command line: reference/cli.md
      - Study file: reference/study-file.md
      - Session logs: reference/log-format.md
      - Data dictionary: reference/data-dictionary.md
      - Simulated population: reference/population.md
  - The paper and lfdtui:
      - Design choices: paper/design.md
      - Calibration: paper/calibration.md
      - Power of the default study: paper/power.md
  - Development:
      - Architecture: development/architecture.md
      - Tests: development/testing.md
      - Learners and explanations: development/learners.md
      - The bench: development/bench.md
      - Extending lfdtui: development/extending.md
  - Changelog: changelog.md
