site_name: acv-cosim
site_description: Fixed-time sliding mode control of air-cushion vehicles, co-simulated with FMUs and flown through ArduPilot and PX4
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks.py
exclude_docs: |
  *.py
  sweeps/
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
validation:
  links:
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
nav:
  - Home: index.md
  - Guides:
      - Simulate a scenario: guide/sim.md
      - Replay a log: guide/replay.md
      - Sweeps: guide/sweep.md
      - Fly a craft (acv hil): guide/hil.md
      - ArduPilot SITL: guide/sitl-ardupilot.md
      - PX4 SITL: guide/sitl-px4.md
      - Identify your craft: guide/identify.md
      - Your own plant FMU: guide/your-plant-fmu.md
      - The controller in other FMI tools: guide/export.md
  - Reference:
      - Commands: reference/cli.md
      - Scenario keys: reference/scenario.md
      - Exit statuses: reference/exit-status.md
  - Design:
      - The paper, as implemented: spec.md
      - The controllers: design/controller.md
      - The vehicle controller: vehicle_controller.md
      - The NMPC: nmpc.md
      - The runtime and the log: design/runtime.md
      - Bad input and how a run ends: design/errors.md
      - The plant FMU: design/plant-fmu.md
      - Architecture: architecture.md
  - Results:
      - Benchmarks: results/benchmarks.md
      - "The circle: ours against ArduPilot": results/vs_ardupilot.md
      - "The figure eight: ours against Rover AUTO and FOLLOW": results/vs_ardupilot_auto.md
      - "The circle: ours against PX4": results/vs_px4.md
      - "The circle: ours against PX4, on an RTK GNSS": results/vs_px4_rtk.md
      - The vehicle scenarios: results/vehicle_table.md
      - The planner beside the control task: results/planner.md
      - "Through the autopilots, against the simulated clock": results/link_emulation.md
      - The loop in other FMI masters: results/loop_export.md
      - acv sim against simulate_fmu: results/cosim.md
      - The plant FMU per tick: results/fmu_step.md
      - One controller step: results/controller_step.md
      - The log's format: results/log_format.md
      - Memory by run length: results/memory.md
      - Replay speed: results/replay.md
      - Sweeps on Dask: results/sweep.md
      - Other exporters' plant FMUs: results/plant_fmus.md
      - The RK4 step inside acv identify: results/identify_step.md
      - Where Theorem 3 holds: region_of_attraction.md
  - Developing: development.md
  - Changelog: changelog.md
