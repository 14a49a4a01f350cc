"""The shipped scenarios load on both supported Drakes (1.51.1 on Python 3.11, 1.58.0 on 3.12)."""

from pathlib import Path

from pydrake.common.yaml import yaml_load

from ftismc_drake.station.scenario import SCENARIOS_DIR

# SimulatorConfig's fields in both versions: 1.58 removed publish_every_time_step (which 1.51
# still has, default false), so a scenario that sets it loads on 3.11 and fails on 3.12.
SIMULATOR_FIELDS_IN_BOTH = {"integration_scheme", "max_step_size", "accuracy", "use_error_control",
                            "start_time", "target_realtime_rate"}


def test_no_shipped_scenario_sets_a_simulator_field_that_one_drake_lacks():
    extra = {}
    for path in sorted(Path(SCENARIOS_DIR).glob("*.yaml")):
        keys = set(yaml_load(filename=str(path)).get("simulator", {}) or {})
        if keys - SIMULATOR_FIELDS_IN_BOTH:
            extra[path.name] = sorted(keys - SIMULATOR_FIELDS_IN_BOTH)
    assert not extra, f"simulator fields that Drake 1.51.1 or 1.58.0 rejects: {extra}"
