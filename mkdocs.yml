site_name: gearjax
site_description: Nonlinear dynamics of spur-gear transmissions in JAX
repo_name: gearjax
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false            # system fonts: the site works offline
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
    - search.suggest
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      accent: amber

hooks:
  - docs/hooks.py

exclude_docs: |
  /*.py
  /notebooks/README.md

plugins:
  - search
  - autorefs
  - mkdocs-jupyter:
      execute: false       # the notebooks are committed executed (docs/figures.py)
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: null          # the docstrings are Markdown (equinox's style)
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_bases: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 3

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:
      generic: true

extra_javascript:
  - javascripts/katex.js
  - javascripts/vendor/katex.min.js
  - javascripts/vendor/auto-render.min.js
extra_css:
  - javascripts/vendor/katex.min.css

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - A bifurcation diagram and its analysis: tutorials/bifurcation.md
      - A 2-D stability map: tutorials/stability-map.md
      - Stable ranges by gradient: tutorials/stable-ranges.md
      - The gear engineer's measures: tutorials/gear-measures.md
      - "Is my gearbox quiet?": tutorials/quiet-gearbox.md
      - Reproducing a figure of the paper: tutorials/paper-figure.md
  - How-to guides:
      - how-to/index.md
      - Resume an interrupted sweep: how-to/resume.md
      - Shard a sweep and merge the shards: how-to/shard.md
      - Work in SI units: how-to/si-units.md
      - Find a periodic orbit and its multipliers: how-to/periodic-orbit.md
      - Compute Lyapunov exponents: how-to/lyapunov.md
      - Trace the edge of a stable region: how-to/boundary.md
      - Continue a branch: how-to/continuation.md
      - Continue a bifurcation in two parameters: how-to/bifurcation-curves.md
      - Find an orbit by harmonic balance: how-to/harmonic-balance.md
      - Find coexisting attractors and basins: how-to/attractors.md
      - Optimise a design: how-to/optimise.md
      - Use the paper's equations as printed: how-to/paper-equations.md
      - Use float32: how-to/float32.md
      - Use Dask: how-to/dask.md
      - Control the caches: how-to/caches.md
  - Concepts:
      - The model: model.md
      - The numerics: concepts/numerics.md
      - Motion classes and stability: analysis.md
      - Continuation: continuation.md
      - Gradients and optimisation: optimization.md
      - The file format: hdf5.md
  - Which function when: choosing.md
  - Vocabulary: vocabulary.md
  - Notebooks:
      - Exploring: notebooks/explore.ipynb
      - The paper's figures: notebooks/paper_figures.ipynb
      - Optimising a design: notebooks/optimization.ipynb
  - Reference:
      - reference/index.md
      - The model: reference/model.md
      - Design and units: reference/design.md
      - Integration: reference/integrate.md
      - Orbits and exponents: reference/orbits.md
      - Analysis: reference/analysis.md
      - Search and continuation: reference/search.md
      - Sweeps and files: reference/sweep.md
      - Presets: reference/presets.md
      - Plotting: reference/plot.md
      - Errors: reference/errors.md
      - Command line: reference/cli.md
  - Performance: performance.md
  - Reproduction: reproduction.md
  - Limitations: limitations.md
  - Changelog: changelog.md
  - How to cite: citing.md
