# The documentation site: `mkdocs build --strict -f docs/mkdocs.yml -d SITE` (pip install -e '.[docs]').
# Pages are in docs/src/; docs/hooks.py generates the CLI reference from the parsers, the
# measurement tables from docs/src/data/*.json, and brings in the pictures of docs/*.png.
site_name: flaregen
site_description: A code-generating compiler of polynomial-optics kernels for physically based lens flares
docs_dir: src
site_dir: site  # docs/site, ignored by git; .ci/run builds into a temporary folder instead
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

hooks:
  - hooks.py

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [..]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false  # the types are in the signatures where there are any
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Tutorials:
      - A first render: tutorials/first-render.md
      - Lens files: tutorials/lens-files.md
      - Shots: tutorials/shots.md
  - Guides:
      - Render a shot on a cluster: guide/clusters.md
      - Manage the build cache: guide/cache.md
      - Choose compiler flags: guide/compiler-flags.md
      - Compare kernel forms: guide/kernel-forms.md
      - Composite the EXR layers: guide/compositing.md
      - Rank ghosts by their energy: guide/ghost-report.md
      - Render interactively: guide/interactive.md
  - Reference:
      - Command line: reference/cli.md
      - Conventions: reference/conventions.md
      - Lens file format: reference/lens-format.md
      - Python API: reference/api.md
      - Kernel ABI: reference/kernel-abi.md
      - Render plan: reference/render-plan.md
      - Environment: reference/environment.md
  - Explanation:
      - The polynomial method: explanation/polynomial-optics.md
      - The pipeline: explanation/pipeline.md
      - Per-light and piecewise fits: explanation/fitted-kernels.md
      - The raster: explanation/raster.md
      - Coatings: explanation/coatings.md
  - Measurements:
      - measurements/index.md
      - Kernels: measurements/kernels.md
      - Rendering and builds: measurements/rendering.md
      - Accuracy: measurements/accuracy.md
      - Shots: measurements/shots.md
  - Changelog: CHANGELOG.md
