site_name: efuzzy
site_description: Evolving fuzzy state-space learning and LMI-certified online control (SS-FBeM)
repo_name: efuzzy
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  /_ext/

theme:
  name: material
  font: false            # system fonts: the site loads nothing from the network
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

nav:
  - Home: index.md
  - Architecture: architecture.md
  - Results: results.md
  - Peers: peers.md
  - Paper notes:
      - paper-notes.md
      - The paper's equations: equations.md
      - Learner: notes/learner.md
      - LMI side: notes/lmi.md
      - Study runner: notes/study.md
      - Control of the new plants: notes/plants-control.md
      - Abrupt changes: notes/change-detection.md
  - Studies: studies.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Real systems: real-systems.md
  - Tutorials:
      - Add a plant in 20 lines: tutorials/add-a-plant.md
      - Add a designer: tutorials/add-a-designer.md
      - Drive the controller from your own loop: tutorials/online-gymnasium.md
  - Plants: notes/plants.md
  - Learners: learners.md
  - API reference:
      - api/index.md
      - Top level: api/efuzzy.md
      - Interfaces: api/interfaces.md
      - Value types and errors: api/types.md
      - Registry: api/registry.md
      - Plants: api/plants.md
      - Learners: api/learners.md
      - Designers: api/designers.md
      - LMI problems: api/lmi.md
      - Solvers: api/solvers.md
      - Closed loop: api/loop.md
      - Metrics: api/metrics.md
      - Studies: api/study.md
      - Experiments, figures, CLI: api/experiments.md
      - Testing: api/testing.md

extra:
  generator: false

extra_css:
  - assets/katex/katex.min.css
  - assets/stylesheets/extra.css

extra_javascript:
  - assets/katex/katex.min.js
  - assets/javascripts/katex-init.js

hooks:
  - docs/_ext/autolink.py

validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/_ext/rst_markup.py:RstMarkup
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            show_if_no_docstring: false
            signature_crossrefs: true
            docstring_options:
              warn_unknown_params: true
