"""lag_damping.need_torque_repeat: the torque sign only for a limit reached again T_r after it
was first reached (docs/stability.md, ninth session)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams

H = 1e-3
LIMIT = 12.0


def need_trace(repeat: float, passes: list[tuple[float, float]], until: float = 1.2) -> tuple[np.ndarray, np.ndarray]:
    """(t, need) sampled every ms while the torque command is 0.95 of the limit inside each
    (start, end) of `passes` (s) and 0.5 of it outside; the arm and the port calm."""
    params = LagDampingParams(need_damping_ratio=1.0, need_torque=0.9, need_torque_repeat=repeat, need_energy=1.0)
    system = LagDamping(1, H, 0.0, params, mass=20.0, torque_limit=[LIMIT])
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("velocity").FixValue(context, [0.0])
    system.GetInputPort("force").FixValue(context, [0.0])
    torque = system.GetInputPort("torque")
    times, need = [], []
    for k in range(int(round(until / H))):
        t = k * H
        on = any(a <= t < b for a, b in passes)
        torque.FixValue(context, [(0.95 if on else 0.5) * LIMIT])
        simulator.AdvanceTo(t + 0.5 * H)  # the update at t reads the command held from t
        times.append(t)
        need.append(system.GetOutputPort("need").Eval(context)[0])
    return np.array(times), np.array(need)


def test_the_first_swings_passing_is_not_a_sign_and_a_passing_repeat_later_is():
    swing, again = (0.100, 0.150), (0.700, 0.720)  # the second 0.6 s after the first
    t, need = need_trace(0.5, [swing, again])
    assert not np.any(need[t < 0.6])
    fired = t[need > 0.5]
    # From the first sample of the second passing to its last: 0.6 s >= T_r = 0.5 s after 0.100.
    assert fired[0] == pytest.approx(0.700) and fired[-1] == pytest.approx(0.719)
    # A second passing 0.49 s after the first is still the first swing's.
    t, need = need_trace(0.5, [swing, (0.590, 0.595)])
    assert not np.any(need > 0.5)
    # Inside one long passing the sign starts T_r after its start.
    t, need = need_trace(0.5, [(0.100, 0.800)])
    assert t[need > 0.5][0] == pytest.approx(0.600)
    # T_r = 0: the sign as it was, from the first sample past s_on.
    t, need = need_trace(0.0, [swing, again])
    assert t[need > 0.5][0] == pytest.approx(0.100)


def test_the_repeat_state_is_built_only_where_the_torque_sign_is_read():
    params = LagDampingParams(need_damping_ratio=1.0, need_torque_repeat=0.5)
    with_torque = LagDamping(1, H, 0.0, params, mass=20.0, torque_limit=[LIMIT]).CreateDefaultContext()
    without = LagDamping(1, H, 0.0, params, mass=20.0).CreateDefaultContext()
    plain = LagDamping(1, H, 0.0, LagDampingParams(need_damping_ratio=1.0), mass=20.0,
                       torque_limit=[LIMIT]).CreateDefaultContext()
    assert with_torque.get_discrete_state(0).size() == plain.get_discrete_state(0).size() + 2
    assert without.get_discrete_state(0).size() == plain.get_discrete_state(0).size()
