"""Scenarios: the schema of a scenario file (schema), its decoding with errors that name the key
(validation), files, built-ins, `extends` and overrides (loader), and the decoded scenario
(scenario)."""

from controller_runtime.scenario.loader import (
    BUILTIN_DIR,
    builtin_scenarios,
    dotted,
    load_scenario,
    merge,
    parse_scenario,
    with_overrides,
)
from controller_runtime.scenario.scenario import Scenario
from controller_runtime.scenario.schema import DISTURBANCE_KEYS, ScenarioConfig
from controller_runtime.scenario.validation import decode

__all__ = ["BUILTIN_DIR", "DISTURBANCE_KEYS", "Scenario", "ScenarioConfig", "builtin_scenarios",
           "decode", "dotted", "load_scenario", "merge", "parse_scenario", "with_overrides"]
