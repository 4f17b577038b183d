# The documentation site: `pip install -e '.[docs]' && mkdocs build --strict` (writes site/).
site_name: relaxhover
site_description: Relaxed-hover equilibria, optimal benchmarks and passive fault-tolerant control for quadrotors that lose rotors
docs_dir: docs
site_dir: site
# the stored results that generated fragments are rendered from (tools/docgen) are data, not pages
exclude_docs: |
  results/

# every link is checked (mkdocs' defaults only report broken anchors and unrecognized links as INFO)
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - def_list
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            # private and dunder members (__getattr__, __post_init__) are not part of the API
            filters: ["!^_"]

nav:
  - Getting started: index.md
  - Examples: examples.md
  - User guide: user-guide.md
  - How-to:
      - Survivability sweeps: sweep.md
      - Exporting the controller as C: export.md
      - The failure-aware LQR: lqr.md
  - Reference:
      - Command line: reference/cli.md
      - "summary.json of a report": reference/summary-json.md
      - No-recovery certificates: certificate.md
      - The model: model.md
      - API:
          - relaxhover: reference/api/relaxhover.md
          - ocp: reference/api/ocp.md
          - analysis: reference/api/analysis.md
          - analysis.certificate: reference/api/analysis-certificate.md
  - Explanation:
      - The optimal benchmark: ocp.md
      - The triple failure from hover: ocp-from-hover.md
      - Architecture: architecture.md
