"""Desired path (eq 11), human push (eq 36) and admittance filter (eq 10) through the Simulator."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from scipy.integrate import solve_ivp

from ftismc_drake.admittance import AdmittanceFilter
from ftismc_drake.human_force import HumanForce, push_profile
from ftismc_drake.trajectory import DesiredTrajectory


def eq36(t, a):
    if t < 10 or t >= 21:
        return 0.0
    if t < 11:
        return a * (1 - np.cos(np.pi * t))
    if t < 20:
        return 2 * a
    return a * (1 + np.cos(np.pi * t))


def test_push_profile_is_eq36():
    for t in np.linspace(0, 30, 3001):
        assert 5.0 * push_profile(t, 10.0, 21.0, 1.0) == pytest.approx(eq36(t, 5.0), abs=1e-12)


def test_desired_path_is_eq11_with_consistent_derivatives():
    traj = DesiredTrajectory([0, 0], 0.14, 0.5, [1, 0], [0, 1])
    for t in (0.0, 1.3, 7.7):
        y = traj.evaluate(t)
        np.testing.assert_allclose(y[:2], [0.14 * np.cos(0.5 * t), 0.14 * np.sin(0.5 * t)], atol=1e-15)
        h = 1e-6
        np.testing.assert_allclose(y[2:4], (traj.evaluate(t + h)[:2] - traj.evaluate(t - h)[:2]) / (2 * h), atol=1e-9)
        np.testing.assert_allclose(y[4:6], (traj.evaluate(t + h)[2:4] - traj.evaluate(t - h)[2:4]) / (2 * h), atol=1e-9)


def test_admittance_matches_an_independent_solution(two_link):
    km, kb, kk = np.array([20.0, 20.0]), np.array([20.0, 20.0]), np.array([100.0, 100.0])
    amplitudes = np.array([5.0, -3.0])
    builder = DiagramBuilder()
    traj = builder.AddSystem(DesiredTrajectory([0, 0], 0.14, 0.5, [1, 0], [0, 1]))
    S = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    human = builder.AddSystem(HumanForce(two_link, "ee", [0, 0, 0], S, amplitudes, 10.0, 21.0, 1.0))
    adm = builder.AddSystem(AdmittanceFilter(km, kb, kk))
    builder.Connect(traj.get_output_port(), adm.GetInputPort("desired"))
    builder.Connect(human.GetOutputPort("task_force"), adm.GetInputPort("force"))
    log = LogVectorOutput(adm.get_output_port(), builder, 0.01)
    diagram = builder.Build()
    sim = Simulator(diagram)
    integrator = sim.get_mutable_integrator()
    integrator.set_target_accuracy(1e-10)
    sim.AdvanceTo(30.0)
    data = log.FindLog(sim.get_context())
    t, ref = data.sample_times(), data.data()

    # Independent: scipy's DOP853 on k_m xi'' + k_b xi' + k_k xi = f_e(t), segment by segment
    # so its error control never straddles the kinks of eq 36.
    def rhs(tt, z):
        f = np.array([eq36(tt, a) for a in amplitudes])
        return np.concatenate([z[2:], (f - kb * z[2:] - kk * z[:2]) / km])

    z0, sol_t, sol_z = np.zeros(4), [], []
    for lo, hi in [(0, 10), (10, 11), (11, 20), (20, 21), (21, 30)]:
        ts = t[(t >= lo) & (t < hi)] if hi < 30 else t[t >= lo]
        s = solve_ivp(rhs, (lo, hi), z0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts, dense_output=True)
        sol_t.append(s.t)
        sol_z.append(s.y)
        z0 = s.sol(hi)
    xi = np.concatenate(sol_z, axis=1)
    x_d = np.vstack([0.14 * np.cos(0.5 * t), 0.14 * np.sin(0.5 * t)])
    np.testing.assert_allclose(np.concatenate(sol_t), t, atol=1e-12)
    np.testing.assert_allclose(ref[:2], x_d + xi[:2], atol=1e-6)
    xdot_d = np.vstack([-0.07 * np.sin(0.5 * t), 0.07 * np.cos(0.5 * t)])
    np.testing.assert_allclose(ref[2:4], xdot_d + xi[2:], atol=1e-6)
    # The push moves the reference (10 N / 100 N/m = 0.1 m at steady state), then lets go: the
    # filter (zeta = 0.22, decay rate 0.5 /s) has shed 90 % of the offset 8 s after release.
    assert np.max(np.abs(xi[0])) > 0.09
    assert np.all(np.abs(xi[:, t > 29.0]) < 0.1 * np.max(np.abs(xi), axis=1, keepdims=True))
