"""Desired path (eq 11), human push (eq 36) and admittance filter (eq 10) through the Simulator."""

import numpy as np
import pydrake.symbolic as sym
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, SymbolicVectorSystem
from scipy.integrate import solve_ivp

from ftismc_drake.systems.admittance import AdmittanceFilter
from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.systems.human_force import HumanForce, push_profile, push_profile_expression
from ftismc_drake.systems.trajectory import DesiredTrajectory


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


def profile_edges(t_on, t_off, ramp):
    """The branch boundaries of push_profile and their floating-point neighbours."""
    edges = [t_on, t_on + ramp, t_off - ramp, t_off]
    return edges + [np.nextafter(e, -np.inf) for e in edges] + [np.nextafter(e, np.inf) for e in edges]


def test_push_expression_is_push_profile(rng):
    t = sym.Variable("t")
    for t_on, t_off, ramp in [(10.0, 21.0, 1.0), (0.2, 1.5, 0.3), (3.7, 9.1, 1.3)]:
        e = push_profile_expression(t, t_on, t_off, ramp)
        times = np.concatenate([rng.uniform(t_on - 1.0, t_off + 1.0, 2000), profile_edges(t_on, t_off, ramp)])
        for tt in times:
            p = push_profile(tt, t_on, t_off, ramp)
            assert abs(e.Evaluate({t: tt}) - p) <= 1e-15 * abs(p), (t_on, t_off, ramp, tt)


def test_human_force_ports_in_drake(two_link, rng):
    S = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    amplitudes = np.array([5.0, -3.0])
    t_on, t_off, ramp = 0.2, 1.5, 0.3
    human = HumanForce(two_link, "ee", [0.01, 0.0, 0.02], S, amplitudes, t_on, t_off, ramp)
    assert isinstance(human.GetSubsystemByName("eq36"), SymbolicVectorSystem)  # evaluated in C++
    ee = two_link.GetFrameByName("ee")
    p_BoBq_B = ee.GetFixedPoseInBodyFrame().multiply([0.01, 0.0, 0.02])
    ctx = human.CreateDefaultContext()
    # Random order, so the spatial force's reuse of its last value is exercised across changes.
    times = rng.permutation(np.concatenate([rng.uniform(0.0, 2.0, 300), profile_edges(t_on, t_off, ramp)]))
    for t in times:
        ctx.SetTime(t)
        f = human.GetOutputPort("task_force").Eval(ctx)
        expected = amplitudes * push_profile(t, t_on, t_off, ramp)
        assert np.all(np.abs(f - expected) <= 1e-15 * np.abs(expected)), t
        (force,) = human.GetOutputPort("spatial_forces").Eval(ctx)
        assert force.body_index == ee.body().index()
        np.testing.assert_array_equal(force.p_BoBq_B, p_BoBq_B)
        np.testing.assert_array_equal(force.F_Bq_W.rotational(), np.zeros(3))
        np.testing.assert_array_equal(force.F_Bq_W.translational(), S.T @ expected)


def test_human_force_pushes_the_arm_in_a_continuous_simulation(two_link):
    # A stateless SymbolicVectorSystem would abort the process here (Drake's
    # DoCalcTimeDerivatives requires dynamics), hence eq36's zero-derivative state.
    S = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    amplitudes = np.array([5.0, -3.0])
    t_on, t_off, ramp, t_end = 0.1, 0.6, 0.2, 0.7
    builder = DiagramBuilder()
    plant = builder.AddSystem(two_link)
    human = builder.AddSystem(HumanForce(plant, "ee", [0, 0, 0], S, amplitudes, t_on, t_off, ramp))
    builder.Connect(human.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    sim = Simulator(builder.Build())
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    ctx = sim.get_mutable_context()
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    plant.get_actuation_input_port().FixValue(plant_ctx, np.zeros(2))
    q0 = np.array([0.5236, 2.0944])
    plant.SetPositions(plant_ctx, q0)
    sim.AdvanceTo(t_end)
    assert ctx.get_time() == t_end
    x_drake = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(ctx))

    # Independent of the spatial-force path: the push as the joint torque J^T S^T f_e(t) at the
    # end-effector origin, on a second copy of the arm; scipy integrates segment by segment so
    # its error control never straddles the kinks of the profile.
    arm = make_model_plant("two_link.sdf")
    arm_ctx = arm.CreateDefaultContext()
    ee, world = arm.GetFrameByName("ee"), arm.world_frame()

    def rhs(t, z, sign):
        arm.SetPositionsAndVelocities(arm_ctx, z)
        J = arm.CalcJacobianTranslationalVelocity(arm_ctx, JacobianWrtVariable.kV, ee, np.zeros(3), world, world)
        tau = arm.CalcGravityGeneralizedForces(arm_ctx) - arm.CalcBiasTerm(arm_ctx)
        tau += sign * J.T @ (S.T @ (amplitudes * push_profile(t, t_on, t_off, ramp)))
        return np.concatenate([z[2:], np.linalg.solve(arm.CalcMassMatrix(arm_ctx), tau)])

    def solve(sign):
        z = np.concatenate([q0, np.zeros(2)])
        for lo, hi in [(0.0, t_on), (t_on, t_on + ramp), (t_on + ramp, t_off - ramp), (t_off - ramp, t_off), (t_off, t_end)]:
            z = solve_ivp(rhs, (lo, hi), z, method="DOP853", rtol=1e-12, atol=1e-12, args=(sign,)).y[:, -1]
        return z

    ref = solve(1.0)
    # Without the push, or pushed the other way, the arm ends elsewhere.
    assert np.max(np.abs(solve(0.0) - ref)) > 0.05 and np.max(np.abs(solve(-1.0) - ref)) > 0.05
    np.testing.assert_allclose(x_drake, ref, atol=1e-8)


@pytest.mark.parametrize("t_on, t_off, ramp", [(2.5, 4.0, 0.4), (0.0, 3.0, 1.5), (7.3, 9.0, 0.25)])
def test_push_profile_at_other_onsets_and_ramps(t_on, t_off, ramp):
    """eq 36 generalised, written as half-sine squares: 2 sin^2(pi (t - t_on) / (2 ramp)) up,
    2 and then 2 cos^2(pi (t - t_off + ramp) / (2 ramp)) down. At t_on = 10, ramp = 1 the
    phase pi (t - t_on) / ramp equals pi t minus a multiple of 2 pi, which hides a profile
    that forgets t_on or ramp; here it does not."""

    def expected(t):
        if t < t_on or t >= t_off:
            return 0.0
        if t < t_on + ramp:
            return 2.0 * np.sin(np.pi * (t - t_on) / (2.0 * ramp)) ** 2
        if t < t_off - ramp:
            return 2.0
        return 2.0 * np.cos(np.pi * (t - (t_off - ramp)) / (2.0 * ramp)) ** 2

    for t in np.concatenate([np.linspace(t_on - 0.5, t_off + 0.5, 1201), profile_edges(t_on, t_off, ramp)]):
        assert push_profile(t, t_on, t_off, ramp) == pytest.approx(expected(t), abs=1e-12), t
    # Half way up and half way down it is 1; it is continuous at every edge.
    assert push_profile(t_on + ramp / 2, t_on, t_off, ramp) == pytest.approx(1.0, abs=1e-12)
    assert push_profile(t_off - ramp / 2, t_on, t_off, ramp) == pytest.approx(1.0, abs=1e-12)
    for edge in (t_on, t_on + ramp, t_off - ramp, t_off):
        below, above = (push_profile(t, t_on, t_off, ramp) for t in (edge - 1e-9, edge + 1e-9))
        assert abs(below - above) < 1e-6, edge


def test_systems_check_their_parameters_at_construction(two_link):
    """A system given parameters that cannot fit each other (or its plant) refuses them with one
    line naming the parameter, as Drake's own systems do; the scenario never reaches them."""
    from ftismc_drake.arms.plant import set_joint_damping
    from ftismc_drake.systems.controllers.torque import PostureGains, TaskForceToTorque
    from ftismc_drake.systems.disturbance import LumpedDisturbance

    S = np.eye(3)[:2]
    cases = [
        (lambda: DesiredTrajectory([0, 0], 0.14, 0.5, [1, 0, 0], [0, 1]), r"^DesiredTrajectory.e1: must have 2 entries"),
        (lambda: AdmittanceFilter([20, 20], [20], [100, 100]), r"^AdmittanceFilter.damping: must have 2 entries"),
        (lambda: AdmittanceFilter([0, 20], [20, 20], [100, 100]), r"^AdmittanceFilter.mass: must be > 0"),
        (lambda: HumanForce(two_link, "ee", [0, 0, 0], S, [5.0], 1.0, 3.0, 1.0), r"^HumanForce.amplitudes: must have 2"),
        (lambda: HumanForce(two_link, "tip", [0, 0, 0], S, [5, 5], 1.0, 3.0, 1.0), r"^HumanForce.frame: no frame 'tip'"),
        (lambda: LumpedDisturbance(2, (0, 2)), r"^LumpedDisturbance.joints: must be two distinct joint indices 0..1"),
        (lambda: TaskForceToTorque(2, 2, PostureGains(), [0.1, 0.2, 0.3]), r"^TaskForceToTorque: q_posture must have 2"),
        (lambda: set_joint_damping(two_link, [0.1]), r"^set_joint_damping: damping must have 2 entries"),
    ]
    for build, message in cases:
        with pytest.raises(ValueError, match=message):
            build()


def test_human_force_refuses_ramps_that_do_not_fit_between_on_and_off(two_link):
    S = np.eye(3)[[0, 2]]
    HumanForce(two_link, "ee", [0, 0, 0], S, [5.0, 5.0], 1.0, 3.0, 1.0)  # t_off = t_on + 2 ramp: fits
    for t_on, t_off, ramp in [(1.0, 2.9, 1.0), (4.0, 4.5, 0.3), (1.0, 3.0, 0.0)]:
        with pytest.raises(ValueError, match=r"^HumanForce: needs ramp > 0 and t_off >= t_on \+ 2 ramp"):
            HumanForce(two_link, "ee", [0, 0, 0], S, [5.0, 5.0], t_on, t_off, ramp)
