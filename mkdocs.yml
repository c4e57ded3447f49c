site_name: PhyPlan
site_description: Physical task planning with physics-informed skill networks, MCTS and GP adaptation
repo_url: https://github.com/phyplan/phyplan
edit_uri: ""
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

exclude_docs: |
  hooks.py

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            docstring_style: sphinx
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true

# Pages by kind (Diátaxis). "Topics" collects each area's own page (composition, hardening, robot, comparisons,
# planning, ...): add new ones there.
nav:
  - Home: index.md
  - Tutorials:
      - A tour: tutorials/tour.md
      - Your first plugin: tutorials/first-plugin.md
      - Your first task file: tutorials/first-task-file.md
      - Write a learned skill: tutorials/learned-skill.md
  - How-to guides:
      - Results, reports and exports: how-to/results.md
      - Experiments and the paper's comparison: how-to/experiments.md
      - The Python API: how-to/python-api.md
      - Gymnasium environments: how-to/gymnasium.md
      - Perception: how-to/perception.md
      - Robot execution: how-to/robot-execution.md
      - The LLM planner: how-to/llm-planner.md
      - Add a skill: how-to/new-skill.md
      - Add a simulator backend: how-to/new-backend.md
  - Reference:
      - Command line: reference/cli.md
      - Plugin hooks: reference/hooks.md
      - Interfaces: reference/interfaces.md
      - Task files: reference/task-file.md
      - Object types: reference/objects.md
      - Experiment files: reference/experiment-file.md
      - Plugin options: reference/options.md
      - Results files: reference/results-files.md
      - Python API: reference/api.md
  - Explanation:
      - The tasks: explanation/tasks.md
      - Skills: explanation/skills.md
      - The PhyPlan planner: explanation/planner.md
      - Baselines: explanation/baselines.md
      - Benchmarks and their figures: explanation/benchmarks.md
  - Topics:
      - Overview: topics.md
      - Composing tasks from YAML: composition.md
      - Planning quality: planning.md
      - Fair comparisons: comparisons.md
      - Hardening: hardening.md
      - Robot execution in one world: robot.md
      - The MuJoCo backend: mujoco.md
  - Architecture: architecture.md
  - Development: development.md
  - Changelog: changelog.md
