# The documentation site: mkdocs-material + mkdocstrings. Build: `mkdocs build --strict` (or `make docs`);
# preview: `mkdocs serve`. Install: pip install -e ".[docs]". Everything builds offline: no web fonts, no
# plugin that fetches at build time.
site_name: usvnav
site_description: Deep-RL path planning for unmanned surface vehicles and three-vessel formations (Zhou et al., IEEE Access 2019)
docs_dir: docs
strict: true

# Helpers of the build, not pages.
exclude_docs: |
  gen_cli_reference.py
  gen_modules.py
  griffe_roles.py

theme:
  name: material
  font: false            # no Google Fonts: the system fonts, and nothing fetched when a page opens
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      primary: indigo
      toggle: {icon: material/weather-night, name: Dark mode}
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      primary: indigo
      toggle: {icon: material/weather-sunny, name: Light mode}

# Strict mode turns these warnings into a failed build: a link to a missing page or file, a missing anchor, an
# absolute link, a link mkdocs cannot resolve.
validation:
  nav:
    omitted_files: info
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen_cli_reference.py     # reference/cli.md: the --help of every command, from usvnav.cli.build_parser
        - docs/gen_modules.py           # reference/modules.md: every module's docstring, and the import layers
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            extensions:
              - docs/griffe_roles.py:SphinxRoles   # :func:`x` roles in the docstrings -> `x`
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_if_no_docstring: false

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: false
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: !relative $config_dir   # --8<-- "docs/results/x.txt" from the repository root
      check_paths: true                  # a missing file fails the build

nav:
  - Home: index.md
  - Quick start: quickstart.md
  - Guides:
      - Operator guide: guide/operator.md
      - Researcher guide: guide/researcher.md
      - Frames and maps: guide/maps.md
      - Training: guide/training.md
      - Sweeps: guide/sweeps.md
  - The paper:
      - paper/index.md
      - The formation: paper/formation.md
      - Reproducing the paper: paper/reproduce.md
      - "Report: quick, seeds 0-2": reproduce-quick/REPORT.md
      - "Report: the sweep's summary": reproduce-quick/sweep-summary.md
  - The sea: sea.md
  - The generalist: generalist.md
  - Reference:
      - Command line: reference/cli.md
      - Configurations: reference/configs.md
      - Python API: reference/api.md
      - Run directory: reference/run-directory.md
      - Modules: reference/modules.md
      - Development: development.md
  - Results:
      - measurements/index.md
      - Single USV: measurements/single-usv.md
      - Formation: measurements/formation.md
      - Real harbours: measurements/harbours.md
      - SAC: measurements/sac.md
      - The sea: measurements/sea.md
      - The generalist: measurements/generalist.md
      - Safe routes: measurements/routes.md
      - Traffic: measurements/traffic.md
      - Sweeps: measurements/sweeps.md
      - Reproduction: measurements/reproduction.md
      - Performance: measurements/performance.md
      - Raw results:
          - "bench generated, seed 0": results/bench_generated_seed0.md
          - "bench generated, seed 11 (unseen)": results/bench_generated_seed11_unseen.md
          - "bench paper, seed 0": results/bench_paper_seed0.md
          - "bench paper, seed 5 (unseen)": results/bench_paper_seed5_unseen.md
          - "bench paper in vortices": results/bench_paper_vortices.md
          - "bench harbours, 25 m margin, seed 0": results/bench_harbours_margin25_seed0.md
          - "bench harbours, 25 m margin, seed 1": results/bench_harbours_margin25_seed1.md
          - "bench harbours, 25 m margin, seed 2": results/bench_harbours_margin25_seed2.md
          - "bench imazu, 5 m/s (rl and vo)": results/imazu_5mps.md
          - "bench imazu, rl at 2, 3 and 8 m/s": results/imazu_rl_speeds.md
          - "bench traffic, n 500": results/bench_traffic_n500_seed0.md
          - "bench harbours, 25 m margin, held-out harbours": results/bench_harbours_margin25_heldout_seed5.md
          - "bench harbours, seed 0": results/bench_harbours_seed0.md
          - "bench harbours, seed 1": results/bench_harbours_seed1.md
          - "bench harbours, seed 2": results/bench_harbours_seed2.md
          - "bench harbours, n 1000": results/bench_harbours_n1000_seed0.md
          - "bench harbours, seed 9 (unseen)": results/bench_harbours_seed9_unseen.md
          - "bench harbours, seed 17 (unseen)": results/bench_harbours_seed17_unseen.md
          - "Generalist: lookahead by horizon": results/generalist_lookahead.md
          - "Generalist: three seeds": results/generalist_seeds.md
          - "Generalist: ria maps": results/generalist_ria_maps.md
          - "Formation: re-forming, what was tried": results/flexible_reform.md
          - "Formation: re-forming, seeds 0-2": results/flexible_reform_seeds0-2.md
          - "Formation: learning aids": results/formation_learning_aids.md
          - "Formation: reachability": results/formation_reachability.md
          - "Formation: at 50 px/step": results/formation_at_50px.md
          - "Formation: exploring starts": results/random_start_formation_runs.md
          - "Formation: the viability shield in narrow water": results/shield_invariant.md
          - "Formation: random policy under the shields": results/shield_random_policy_scenarios.md
          - "SAC: single USV": results/sac.md
          - "SAC: formation": results/sac_formation.md
          - "SAC against SB3 SAC": results/sac_vs_sb3.md
          - "Missions in a current": results/sea_missions.md
          - "Sweep: Fig. 10, seeds 0-9": results/sweep_fig10_seeds0-9.md
