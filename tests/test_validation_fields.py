"""Validation that cannot miss a field: one table-driven test generated from the dataclasses.

Every leaf field of `Scenario` (its config dataclasses, the gains dataclasses of
systems/controllers and Drake's SimulatorConfig) is found by introspection. Each must have a
domain in DOMAINS or a reasoned entry in UNCHECKED; a field added later without either fails
`test_every_field_has_a_domain`, and one with a domain that `Scenario.validate()` does not enforce
fails `test_validate_rejects_each_out_of_range_value_by_name`.
"""

import copy
import math
import typing

import pytest
from pydrake.systems.analysis import SimulatorConfig

from ftismc_drake.station.scenario import PulseConfig, Scenario, load_scenario
from ftismc_drake.util.validation import ConfigError, _schema_fields

NAN, INF = math.nan, math.inf

POSITIVE = ("positive", [0.0, -1.0, NAN, INF])
NONNEGATIVE = ("nonnegative", [-1e-3, NAN, INF])
FINITE = ("finite", [NAN, INF, -INF])
FRACTION = ("0 < x < 1", [0.0, 1.0, NAN, INF])  # the fractional exponents of eq 9, 12, 17, 23
ABOVE_ONE = ("x > 1", [1.0, NAN, INF])           # the super-linear exponents
CHOICE = ("one of a list", ["no_such_choice"])

DOMAINS = {
    "duration": POSITIVE,
    "arm.ee_point": FINITE,
    "arm.task_axes": ("distinct world axes", [["x", "w"], ["x", "x"]]),
    "arm.task_origin": FINITE,
    "arm.q0": FINITE,
    "arm.v0": FINITE,
    "arm.torque_limit": POSITIVE,
    "arm.velocity_limit": POSITIVE,
    "arm.torque_rate_limit": POSITIVE,
    "arm.command_delay": ("a whole number of samples >= 0", [-1, 1.5, True]),
    "arm.late_command_fraction": ("0 <= x < 1, with command_delay 1", [-0.1, 1.0, NAN, 0.1]),
    "arm.late_command_seed": ("an integer >= 0", [-1, 1.5, True]),
    "arm.command_ages": ("an existing file, with command_delay 1", ["/no/such/ages.npy"]),
    "mismatch.mass_error_percent": ("x > -100", [-100.0, NAN, INF]),
    "mismatch.length_error_percent": ("x > -100", [-100.0, NAN, INF]),
    "mismatch.payload_kg": NONNEGATIVE,
    "mismatch.payload_point": FINITE,
    "mismatch.joint_friction": NONNEGATIVE,
    "trajectory.center": FINITE,
    "trajectory.radius": NONNEGATIVE,
    "trajectory.rate": NONNEGATIVE,
    "trajectory.phase": FINITE,
    "trajectory.e1": FINITE,
    "trajectory.e2": FINITE,
    "human.amplitudes": FINITE,
    "human.t_on": NONNEGATIVE,
    "human.t_off": ("finite, >= t_on + 2 ramp", [NAN, INF, 11.5]),  # t_on = 10, ramp = 1
    "human.ramp": POSITIVE,
    "human.source": CHOICE,
    "human.recorded.time_offset": FINITE,
    "human.arm_model.stiffness": NONNEGATIVE,
    "human.arm_model.damping": NONNEGATIVE,
    "human.arm_model.goal_times": ("finite, increasing, not empty", [[2.0, 1.0, 3.0], [NAN, 1.0, 2.0], []]),
    "human.arm_model.goal_points": FINITE,
    "sensing.force": CHOICE,
    "sensing.sensor.rate_hz": POSITIVE,
    "sensing.sensor.noise_std": NONNEGATIVE,
    "sensing.sensor.bias": FINITE,
    "sensing.sensor.cutoff_hz": ("positive, below Nyquist", [0.0, -1.0, NAN, INF, 500.0]),  # rate 1 kHz
    "sensing.sensor.seed": ("x >= 0", [-1]),
    "sensing.observer.gain": POSITIVE,
    "sensing.observer.rate_hz": NONNEGATIVE,  # 0 = continuous
    "sensing.fixed_time.rate_bound": POSITIVE,
    "sensing.fixed_time.mu": POSITIVE,
    "sensing.fixed_time.rate_hz": POSITIVE,
    "sensing.fault.kind": CHOICE,
    "sensing.fault.policy": CHOICE,
    "sensing.fault.t_start": NONNEGATIVE,
    "sensing.fault.t_end": ("finite, > t_start", [NAN, INF, 11.0]),  # t_start = 12
    "sensing.fault.limit": POSITIVE,
    "sensing.fault.decay_time": POSITIVE,
    "sensing.fault.rate_hz": POSITIVE,
    "admittance.mass": POSITIVE,
    "admittance.damping": POSITIVE,
    "admittance.stiffness": POSITIVE,
    "admittance.stabilizer": CHOICE,
    "admittance.passivity.max_damping": POSITIVE,
    "admittance.passivity.min_speed": NONNEGATIVE,
    "admittance.index.samples": ("x >= 8", [7, 0]),
    "admittance.index.crossover_hz": ("positive, below Nyquist", [0.0, NAN, INF, 500.0]),  # rate 1 kHz
    "admittance.index.forgetting": FRACTION,
    "admittance.index.force_scale": POSITIVE,
    "admittance.index.rms_samples": ("1..samples", [0, 129]),  # samples = 128
    "admittance.adaptive.critical_index": POSITIVE,
    "admittance.adaptive.max_damping_ratio": ("x >= 1", [0.5, 0.0, NAN, INF]),
    "admittance.adaptive.rise_time": POSITIVE,
    "admittance.adaptive.fall_time": POSITIVE,
    "admittance.tank.initial": ("in [minimum, maximum]", [-1.0, 3.0, NAN]),  # minimum 0.01, maximum 2
    "admittance.tank.minimum": ("x >= 0, < maximum", [-1.0, 5.0, NAN]),
    "admittance.tank.maximum": ("x >= 0 (and > minimum)", [-1.0, NAN, INF]),
    "admittance.lag_damping.safety_factor": POSITIVE,
    "admittance.lag_damping.forgetting_time": POSITIVE,
    "admittance.lag_damping.min_speed": POSITIVE,
    "admittance.lag_damping.max_damping": POSITIVE,
    "admittance.lag_damping.drift_min_speed": POSITIVE,
    "admittance.lag_damping.damping_ratio": NONNEGATIVE,
    "admittance.lag_damping.need_damping_ratio": NONNEGATIVE,
    "admittance.lag_damping.need_joint_speed": ("0 <= x <= 1 (0: off)", [-1e-3, 1.5, NAN, INF]),
    "admittance.lag_damping.need_torque": ("0 <= x <= 1 (0: off)", [-1e-3, 1.5, NAN, INF]),
    "admittance.lag_damping.need_torque_repeat": NONNEGATIVE,
    "admittance.lag_damping.need_energy": NONNEGATIVE,
    "admittance.lag_damping.hand_damping": NONNEGATIVE,
    "metrics.certificate.peak_speed": POSITIVE,
    "metrics.certificate.final_speed": POSITIVE,
    "metrics.certificate.settled_speed": POSITIVE,
    "metrics.certificate.growth": ("x >= 1", [0.5, NAN, INF]),
    "metrics.certificate.energy_tolerance": NONNEGATIVE,
    "disturbance.joints": ("distinct joint indices", [[-1, 1], [1, 1]]),
    "disturbance.scale": FINITE,
    "disturbance.pulses[0].start": NONNEGATIVE,
    "disturbance.pulses[0].end": ("finite, > start", [NAN, INF, 0.5]),  # start = 1 (VALID_ELEMENTS)
    "disturbance.pulses[0].torque": FINITE,
    "environment.table.height": FINITE,
    "environment.table.stiffness": POSITIVE,
    "environment.table.dissipation": NONNEGATIVE,
    "environment.table.friction": NONNEGATIVE,
    "environment.table.stiction_tolerance": POSITIVE,
    "environment.table.tool_radius": POSITIVE,
    "gains.pid.kp": POSITIVE,
    "gains.pid.kd": POSITIVE,
    "gains.pid.ki": NONNEGATIVE,
    "gains.ctc.kp": POSITIVE,
    "gains.ctc.kd": POSITIVE,
    "gains.bsp.lambda1": POSITIVE,
    "gains.bsp.lambda2": POSITIVE,
    "gains.bsp.lambda3": POSITIVE,
    "gains.bsp.alpha": FRACTION,
    "gains.bsp.beta": ABOVE_ONE,
    "gains.bsp.singularity_band": POSITIVE,
    "gains.surface.c": POSITIVE,
    "gains.surface.k1": POSITIVE,
    "gains.surface.k2": POSITIVE,
    "gains.surface.alpha": FRACTION,
    "gains.surface.beta": ABOVE_ONE,
    "gains.surface.k5": POSITIVE,
    "gains.surface.k6": POSITIVE,
    "gains.surface.m": FRACTION,
    "gains.surface.n": ABOVE_ONE,
    "gains.surface.k5_exponent": CHOICE,
    "gains.surface.singular_floor": POSITIVE,
    "gains.reaching.k3": POSITIVE,
    "gains.reaching.k4": POSITIVE,
    "gains.reaching.p": FRACTION,
    "gains.reaching.q": ABOVE_ONE,
    "gains.reaching.linear_k": POSITIVE,
    "gains.reaching.t1_floor": POSITIVE,
    "gains.switching.kind": CHOICE,
    "gains.switching.rho": POSITIVE,
    "gains.switching.epsilon": NONNEGATIVE,
    "gains.switching.phi": POSITIVE,
    "gains.switching.st_k1": POSITIVE,
    "gains.switching.st_k2": POSITIVE,
    "gains.posture.kp": NONNEGATIVE,
    "gains.posture.kd": NONNEGATIVE,
    "gains.posture.damping_ratio": NONNEGATIVE,
    "gains.posture.q_posture": FINITE,
    "control.mode": CHOICE,
    "control.rate_hz": POSITIVE,
    "control.admittance_return_rate": POSITIVE,
    "control.continuous_switching": CHOICE,
    "control.delay_prediction": ("a whole number of samples >= 0", [-1, 1.5, True]),
    "metrics.settling_band": POSITIVE,
    "metrics.rmse_after": NONNEGATIVE,
    "metrics.log_period": POSITIVE,
    "safety.workspace_margin": NONNEGATIVE,
    "safety.singularity_margin": NONNEGATIVE,
    "safety.check_period": POSITIVE,
    "safety.monitor_singularity_margin": NONNEGATIVE,
    "safety.monitor_period": POSITIVE,
    "safety.torque_limit_action": CHOICE,
    "safety.joint_limit_action": CHOICE,
    "simulator.integration_scheme": CHOICE,
    "simulator.max_step_size": POSITIVE,
    "simulator.accuracy": POSITIVE,
    "simulator.start_time": NONNEGATIVE,
    "simulator.target_realtime_rate": NONNEGATIVE,  # 0 = as fast as possible
}

# Fields validate() legitimately leaves alone, and why.
UNCHECKED = {
    "name": "a free label",
    "arm.model": "a file name or path: checked where the model is loaded (a missing file is an error then)",
    "arm.ee_frame": "a frame name: checked against the loaded model when the diagram is built",
    # Booleans: Drake's typed YAML loader refuses anything but true/false.
    "disturbance.enabled": "boolean",
    "control.capture_s0": "boolean",
    "control.anti_windup": "boolean",
    "control.admittance_anti_windup": "boolean (what it needs is checked: tests/test_stability_study.py)",
    "admittance.index.taper": "boolean",
    "admittance.adaptive.scale_mass": "boolean",
    "admittance.passivity.lag_compensation": "boolean",
    "admittance.lag_damping.contact_observer": "boolean (its sensing is checked: tests/test_stabilizers.py)",
    "admittance.lag_damping.model_gate": "boolean (the coupled model: tests/test_stabilizers.py)",
    "admittance.lag_damping.sensor_lag": "boolean (the sensor's lag: tests/test_admittance_anti_windup.py)",
    "admittance.lag_damping.estimate_drift": "boolean (the regression with an intercept: tests/test_stiffness_drift.py)",
    "admittance.lag_damping.hold_estimate": "boolean (the held estimate: tests/test_stiffness_drift.py)",
    "admittance.lag_damping.sensor_energy": "boolean (its rate is checked: tests/test_hand_damping.py)",
    "admittance.lag_damping.need_stored_energy": "boolean (needs the need-driven term: tests/test_stored_energy.py)",
    "admittance.lag_damping.adaptive_law": "boolean (the law off: tests/test_stored_energy.py)",
    "sensing.observer.subtract_disturbance": "boolean",
    "sensing.fixed_time.subtract_disturbance": "boolean",
    "environment.table.enabled": "boolean",
    "human.recorded.file": "a file name or path: checked when the recording is loaded (a missing file is an error then)",
    "safety.preflight": "boolean",
    "safety.monitor": "boolean",
    "simulator.use_error_control": "boolean",
}
# Drake 1.58 dropped SimulatorConfig.publish_every_time_step; 1.51 still has it.
if hasattr(SimulatorConfig(), "publish_every_time_step"):
    UNCHECKED["simulator.publish_every_time_step"] = "boolean"

# Entries an empty list field gets before one of them is made invalid (one per task axis or joint
# of the paper's two-link arm).
EMPTY_LIST_LENGTH = 2


PAPER = load_scenario()


# A valid first element for each list of config dataclasses, so one field of it can be made
# invalid (a new list of dataclasses without an entry here fails the test).
VALID_ELEMENTS = {
    "disturbance.pulses": lambda: PulseConfig(start=1.0, end=2.0, torque=[0.5, -0.5]),
}


def leaf_fields(schema=Scenario, prefix=""):
    """{dotted path: type} of every leaf field, recursing through nested config types and into
    the element type of lists of them (as `path[0]`)."""
    out = {}
    for name, hint in _schema_fields(schema).items():
        path = f"{prefix}.{name}" if prefix else name
        (item, *_) = typing.get_args(hint) or (None,)
        if _schema_fields(hint) is not None:
            out.update(leaf_fields(hint, path))
        elif typing.get_origin(hint) is list and _schema_fields(item) is not None:
            assert path in VALID_ELEMENTS, f"{path}: add a valid element to VALID_ELEMENTS"
            out.update(leaf_fields(item, f"{path}[0]"))
        else:
            out[path] = hint
    return out


def with_value(path, bad):
    """The paper's scenario with `path` set to `bad` (for a list: its first entry, unless `bad`
    is itself a list)."""
    scenario = copy.deepcopy(PAPER)
    *parents, name = path.split(".")
    owner = scenario
    walked = []
    for p in parents:
        if p.endswith("[0]"):
            walked.append(p[:-3])
            setattr(owner, p[:-3], [VALID_ELEMENTS[".".join(walked)]()])
            owner = getattr(owner, p[:-3])[0]
        else:
            walked.append(p)
            owner = getattr(owner, p)
    current = getattr(owner, name)
    if isinstance(current, list) and not isinstance(bad, list):
        value = list(current) or [1.0] * EMPTY_LIST_LENGTH
        value[0] = bad
        bad = value
    setattr(owner, name, bad)
    return scenario


def test_every_field_has_a_domain():
    fields = set(leaf_fields())
    missing = sorted(fields - set(DOMAINS) - set(UNCHECKED))
    assert not missing, f"fields without a domain here or a check in validate(): {missing}"
    assert not set(DOMAINS) & set(UNCHECKED)
    stale = sorted((set(DOMAINS) | set(UNCHECKED)) - fields)
    assert not stale, f"table entries for fields that no longer exist: {stale}"


def test_the_shipped_scenario_is_valid():
    load_scenario().validate()


CASES = [(path, bad) for path, (_, values) in DOMAINS.items() for bad in values]


@pytest.mark.parametrize("path, bad", CASES, ids=[f"{p}={b!r}" for p, b in CASES])
def test_validate_rejects_each_out_of_range_value_by_name(path, bad):
    scenario = with_value(path, bad)
    with pytest.raises(ConfigError) as err:
        scenario.validate()
    assert err.value.field == path, f"{path}={bad!r} was blamed on {err.value.field}: {err.value}"


@pytest.mark.parametrize("path", [p for p, (kind, _) in DOMAINS.items() if kind == "nonnegative"])
def test_zero_is_accepted_where_the_domain_is_nonnegative(path):
    with_value(path, 0.0).validate()
