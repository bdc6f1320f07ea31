# The documentation site: `make docs` builds it offline into site/ (mkdocs build --strict:
# a warning — a broken link, an API object that does not resolve — fails the build).
site_name: stiffcast
site_description: Learning robot stiffness from videos of people working together
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
  font: false  # no web fonts: the site builds and reads offline
markdown_extensions:
  - tables
  - admonition
  - toc: {permalink: true}
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options: {warn_missing_types: false}
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
nav:
  - Home: index.md
  - Design: DESIGN.md
  - Installation: installation.md
  - Command line: cli.md
  - Experiment configs: configs.md
  - Method:
      - Perception: perception.md
      - Learning: learning.md
      - Control and set-up: control.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - Tests: testing.md
  - API reference:
      - Plugin contracts: api/contracts.md
      - Data and configs: api/data.md
      - Controllers: api/controllers.md
      - Learning: api/learning.md
      - Perception: api/perception.md
      - Simulation: api/sim.md
