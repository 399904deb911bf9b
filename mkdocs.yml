# The reference manual: `make docs` builds it into out/docs (offline; open out/docs/index.html).
# `make test` builds it with --strict, so a docstring mkdocstrings cannot parse or a broken link fails CI.
site_name: usv-mpc reference manual
site_description: MPC path following for unmanned surface vessels, over MAVLink
docs_dir: docs
site_dir: out/docs
use_directory_urls: false  # browsable straight from the folder (file://)
strict: true

theme:
  name: material
  font: false  # no web fonts fetched: the manual works offline
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy

plugins:
  - search  # works when served (python -m http.server -d out/docs); Material's offline plugin would load a script
            # from the network for file:// browsing, so it is not used
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            docstring_section_style: table
            show_submodules: true  # a new module of a package appears on its page with no change here
            members_order: source
            filters: ["!^_"]
            show_root_heading: false  # the page title names the package; its docstring opens the page
            show_root_full_path: true
            show_source: false
            show_if_no_docstring: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            heading_level: 2

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true  # a missing included file fails the build

nav:
  - Home: index.md
  - User guide:
      - Run the whole system: guide/stack.md
      - Fly a mission on the simulator: guide/simulator.md
      - Upload a mission from the command line: guide/upload.md
      - Identify a boat: guide/identify.md
      - Point it at a real ArduPilot boat: guide/ardupilot.md
      - Installs, the lock and version checks: guide/dependencies.md
  - Design notes:
      - Overview: design/index.md
      - The paper as implemented: design/paper.md
      - ArduPilot Rover facts: design/ardupilot.md
      - Ray on these machines: design/ray.md
      - The simulated boat at a hold: design/plant.md
  - API reference:
      - usvcore: api/usvcore.md
      - autopilot: api/autopilot.md
      - gcs: api/gcs.md
      - sim: api/sim.md
      - experiments: api/experiments.md
      - web: api/web.md
      - stack: api/stack.md
  - Changelog: changelog.md
