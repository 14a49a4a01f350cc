"""The shipped two-link model reproduces eq 31-34 and 35_1; the disturbance enters as eq 1 says."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import SymbolicVectorSystem
from scipy.integrate import solve_ivp

from ftismc_drake.systems.disturbance import LumpedDisturbance, eq35
from ftismc_drake.systems.task_space import TaskKinematics, TaskSelection

M1, M2, L1, L2, G = 1.5, 1.0, 0.3, 0.3, 9.81


def paper_terms(q, qd):
    c1, c2, s2 = np.cos(q[0]), np.cos(q[1]), np.sin(q[1])
    c12 = np.cos(q[0] + q[1])
    M = np.array([
        [M2 * L2**2 + 2 * M2 * L1 * L2 * c2 + (M1 + M2) * L1**2, M2 * L2**2 + M2 * L1 * L2 * c2],
        [M2 * L2**2 + M2 * L1 * L2 * c2, M2 * L2**2],
    ])  # eq 32
    # C(q, qdot) qdot from eq 31 (erratum 1: eq 33's C12 lacks the qdot_2 factor).
    Cv = np.array([
        -M2 * L1 * L2 * s2 * qd[1] ** 2 - 2 * M2 * L1 * L2 * s2 * qd[0] * qd[1],
        M2 * L1 * L2 * s2 * qd[0] ** 2,
    ])
    Gq = np.array([M2 * L2 * G * c12 + (M1 + M2) * L1 * G * c1, M2 * L2 * G * c12])  # eq 34
    return M, Cv, Gq


def paper_jacobian(q):
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])  # eq 35_1


def test_gravity_constant_is_the_papers(two_link):
    assert two_link.gravity_field().gravity_vector()[2] == pytest.approx(-G)


def test_mass_coriolis_gravity_match_eq31_to_34(two_link, rng):
    ctx = two_link.CreateDefaultContext()
    for _ in range(25):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        two_link.SetPositions(ctx, q)
        two_link.SetVelocities(ctx, qd)
        M, Cv, Gq = paper_terms(q, qd)
        np.testing.assert_allclose(two_link.CalcMassMatrix(ctx), M, atol=1e-10)
        np.testing.assert_allclose(two_link.CalcBiasTerm(ctx), Cv, atol=1e-10)
        # Drake's tau_g is on the right of M vdot + C v = tau_g + tau: it is -G(q).
        np.testing.assert_allclose(two_link.CalcGravityGeneralizedForces(ctx), -Gq, atol=1e-10)


def test_task_model_matches_closed_form(two_link, rng):
    task = TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "z"), (0.0, 0.0))
    kin = TaskKinematics(two_link, task)
    for _ in range(10):
        q, qd = rng.uniform(0.2, 2.8, 2), rng.uniform(-2, 2, 2)
        ts = kin.evaluate(np.concatenate([q, qd]))
        J = paper_jacobian(q)
        np.testing.assert_allclose(ts.J, J, atol=1e-10)
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
        np.testing.assert_allclose(ts.x, [L1 * c1 + L2 * c12, L1 * s1 + L2 * s12], atol=1e-12)
        w1, w12 = qd[0], qd[0] + qd[1]
        Jdot_v = np.array([-L1 * c1 * w1**2 - L2 * c12 * w12**2, -L1 * s1 * w1**2 - L2 * s12 * w12**2])
        M, Cv, Gq = paper_terms(q, qd)
        Minv = np.linalg.inv(M)
        np.testing.assert_allclose(ts.Jdot_v, Jdot_v, atol=1e-10)
        np.testing.assert_allclose(ts.Xi, J @ Minv @ J.T, atol=1e-10)  # eq 5
        np.testing.assert_allclose(ts.Gamma, Jdot_v - J @ Minv @ (Cv + Gq), atol=1e-9)  # erratum 4


def test_initial_end_effector_is_at_0_03(two_link):
    task = TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "z"), (0.0, 0.0))
    np.testing.assert_allclose(TaskKinematics(two_link, task).position([0.5236, 2.0944]), [0.0, 0.3], atol=1e-5)


def test_disturbance_enters_on_the_left_of_eq1(rng):
    dist = LumpedDisturbance(2)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 2)
        c1, s2 = np.cos(q[0]), np.sin(q[1])
        F = np.array([2 * c1 * s2 + 5 * c1**2, -2 * c1 * s2 - 5 * c1**2])  # eq 35
        np.testing.assert_allclose(eq35(*q), F, atol=1e-14)
        np.testing.assert_allclose(dist.evaluate(q), -F, atol=1e-14)


def test_disturbance_port_is_eq35_in_drake(rng):
    # Three joints, the pair reversed and a scale: the port must put -scale F at (i, j) only.
    scale, (i, j) = 1.7, (2, 0)
    dist = LumpedDisturbance(3, joints=(i, j), scale=scale)
    assert isinstance(dist.GetSubsystemByName("eq35"), SymbolicVectorSystem)  # evaluated in C++
    ctx = dist.CreateDefaultContext()
    for _ in range(200):
        x = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        dist.GetInputPort("plant_state").FixValue(ctx, x)
        tau = dist.GetOutputPort("generalized_force").Eval(ctx)
        F = eq35(x[i], x[j])
        assert tau[1] == 0.0
        # Drake evaluates 5 c1^2 as 5 pow(c1, 2), not (5 c1) c1: equal up to a few ulp of the terms.
        c1, s2 = np.cos(x[i]), np.sin(x[j])
        bound = 4 * np.finfo(float).eps * scale * (2 * abs(c1 * s2) + 5 * c1**2)
        assert abs(tau[i] + scale * F[0]) <= bound and abs(tau[j] + scale * F[1]) <= bound


def test_disturbance_runs_in_a_continuous_simulation(two_link):
    # A stateless SymbolicVectorSystem would abort the process here (Drake's
    # DoCalcTimeDerivatives requires dynamics), hence LumpedDisturbance's zero-derivative state.
    builder = DiagramBuilder()
    plant = builder.AddSystem(two_link)
    dist = builder.AddSystem(LumpedDisturbance(2))
    builder.Connect(plant.get_state_output_port(), dist.GetInputPort("plant_state"))
    builder.Connect(dist.GetOutputPort("generalized_force"), plant.get_applied_generalized_force_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    ctx = sim.get_mutable_context()
    plant.get_actuation_input_port().FixValue(plant.GetMyMutableContextFromRoot(ctx), np.zeros(2))
    q0 = np.array([0.5236, 2.0944])
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), q0)
    sim.AdvanceTo(0.5)
    assert ctx.get_time() == 0.5
    assert np.all(dist.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector() == 0.0)
    x_drake = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(ctx))

    # Independent: the unactuated eq 1, M qdd + C qd + G + w F = 0, from eq 32-35.
    def rhs(t, z, w):
        M, Cv, Gq = paper_terms(z[:2], z[2:])
        return np.concatenate([z[2:], np.linalg.solve(M, -Cv - Gq - w * eq35(*z[:2]))])

    def solve(w):
        z0 = np.concatenate([q0, np.zeros(2)])
        return solve_ivp(rhs, (0.0, 0.5), z0, method="DOP853", rtol=1e-12, atol=1e-12, args=(w,)).y[:, -1]

    ref = solve(1.0)
    # Without F, or with F of the other sign, the arm ends far away: the check sees both mistakes.
    assert np.max(np.abs(solve(0.0) - ref)) > 1.0 and np.max(np.abs(solve(-1.0) - ref)) > 1.0
    np.testing.assert_allclose(x_drake, ref, atol=1e-8)
