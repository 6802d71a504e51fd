site_name: swmr
site_description: Real-time motion planning for steerable-wheeled mobile robots under hard steering-rate and wheel-speed limits
docs_dir: docs
strict: true
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/cli_reference.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
nav:
  - Home: index.md
  - Using swmr:
      - Commands: commands.md
      - Layout file: layout.md
      - Plan and reference files: files.md
      - Choreo, PathPlanner, WPILib and ROS: interop.md
      - Sweeps (sizing motors and layouts): sweep.md
  - Embedding the planner:
      - Python API: python.md
      - Serve protocol: serve.md
      - Real-time contract: realtime.md
  - Extending:
      - Plugins: plugins.md
  - Background:
      - How it stays feasible: theory.md
      - Guarantees and faults: guarantees.md
      - Benchmarks: benchmarks.md
  - Development: development.md
