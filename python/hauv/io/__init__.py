"""Files: scenario files (TOML, `scenario_files`), the JSON the command line writes, and
result files (Parquet with the configuration that made them, `result_files`)."""

from .result_files import (
    FORMAT_VERSION,
    RESULT_KINDS,
    Stored,
    config_hash,
    load,
    read_controller,
    read_result,
    read_scenario,
    write_result,
)
from .scenario_files import (
    LAYOUT_PRESETS,
    TOP_KEYS,
    VEHICLE_PRESETS,
    ConfigError,
    apply,
    check,
    controller,
    controller_table,
    json_safe,
    load_toml,
    scenario_table,
    write_json,
)

__all__ = [
    "ConfigError",
    "FORMAT_VERSION",
    "LAYOUT_PRESETS",
    "RESULT_KINDS",
    "Stored",
    "TOP_KEYS",
    "VEHICLE_PRESETS",
    "apply",
    "check",
    "config_hash",
    "controller",
    "controller_table",
    "json_safe",
    "load",
    "load_toml",
    "read_controller",
    "read_result",
    "read_scenario",
    "scenario_table",
    "write_json",
    "write_result",
]
