site_name: thbcad
site_description: Analysis-suitable THB-spline parameterizations of planar CAD faces
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.py

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
  palette:
    scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/griffe_sphinx_roles.py:SphinxRoles
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_submodules: false
            merge_init_into_class: true

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - build123d scripting: guide/build123d.md
      - CadQuery: guide/cadquery.md
      - STEP to meshes (thbcad convert): guide/convert.md
      - G+Smo XML files: guide/gismo.md
      - Point outlines (CSV): guide/outlines.md
      - "Methods: which one when": guide/methods.md
      - Report keys and exit codes: guide/report.md
      - What "certified" means: guide/certified.md
  - Gallery: gallery/index.md
  - API reference:
      - thbcad.parameterize and Result: reference/api.md
      - Boundary: reference/boundary.md
      - Multi-patch (faces with holes): reference/multipatch.md
      - THB splines: reference/splines.md
      - Quality: reference/quality.md
      - Methods: reference/methods.md
      - CAD (OCP): reference/cad.md
      - Export (patches, meshes, outputs): reference/export.md
      - IGA: reference/iga.md
      - I/O (G+Smo, points): reference/io.md
      - Geometry: reference/geometry.md
      - Domains and plots: reference/domains.md
      - Errors and tolerances: reference/errors.md
