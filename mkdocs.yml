# The docs site: `pip install ".[docs]" && mkdocs build --strict` (CI builds it; tests/test_docs.py too).
site_name: underact
site_description: Symbolic models, certified properties, controllers and validated firmware C for underactuated manipulators
docs_dir: docs
exclude_docs: |
  hooks.py
strict: true
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/docs-src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
nav:
  - Home: index.md
  - Tutorials:
      - Your first model: tutorials/first-model.md
      - A URDF to firmware: tutorials/urdf-to-firmware.md
      - Campaigns on a rig: tutorials/campaigns.md
      - Designing a controller: tutorials/design.md
  - Guides:
      - Describing a manipulator: models.md
      - Controllers and the paper's claims: controllers.md
      - Scenarios: guides/scenarios.md
      - Embedding the C in firmware: firmware.md
  - Reference:
      - Commands: commands.md
      - Command-line reference: reference/cli.md
      - Python API: reference/api.md
      - File formats: reference/files.md
      - Checks (underact verify): verify.md
  - Explanation:
      - The paper's errata: explanation/errata.md
      - Campaign notes (how the designs were found): campaigns.md
      - Benchmark notes (how the kernels are chosen): benchmarks.md
  - Results:
      - Campaigns: results/campaigns.md
      - Benchmarks: results/benchmarks.md
