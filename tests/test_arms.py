"""The controllers on arms beyond the paper's: the shipped three- and seven-link models, the
null-space posture term, the model-mismatch options, and 3-D tracking through the Simulator."""

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia

from ftismc_drake.arms.plant import make_model_plant, moving_mass
from ftismc_drake.station.diagram import build_diagram, task_selection
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.systems.controllers import PostureGains
from ftismc_drake.systems.controllers.torque import TaskForceToTorque
from ftismc_drake.arms.models import model_path
from ftismc_drake.station.scenario import Scenario, load_scenario
from ftismc_drake.systems.task_space import TaskKinematics

# The split of each three-link body into its rod and tip sphere, kg (the model's comments).
THREE_LINK_PARTS = {"link1": (0.3, 1.2), "link2": (0.25, 0.8), "link3": (0.2, 0.6)}


def scenario(name: str, *overrides: str) -> Scenario:
    s = load_scenario(f"{name}.yaml")
    for text in overrides:
        s = yaml_load_typed(schema=Scenario, data=text, defaults=s)
    return s


def windowed_rmse(logs: dict, t0: float) -> float:
    """RMSE of |x - x_r| over t >= t0, m."""
    e = (logs["x"] - logs["x_r"])[:, logs["t"] >= t0]
    return float(np.sqrt(np.mean(np.sum(e * e, axis=0))))


def _visuals(link: ET.Element) -> list[tuple[str, dict, np.ndarray]]:
    """(shape, its dimensions, its centre in the link frame) of each visual of a link."""
    out = []
    for visual in link.iter("visual"):
        shape = next(iter(visual.find("geometry")))
        dims = {child.tag: float(child.text) for child in shape}
        xyz = np.array([float(v) for v in visual.find("pose").text.split()[:3]])
        out.append((shape.tag, dims, xyz))
    return out


def test_seven_link_inertias_are_its_solid_cylinders():
    plant = make_model_plant("seven_link.sdf")
    links = [l for l in ET.parse(model_path("seven_link.sdf")).getroot().iter("link") if l.get("name") != "base"]
    assert len(links) == 7
    for link in links:
        (shape, dims, centre), = _visuals(link)
        assert shape == "cylinder"
        body = plant.GetBodyByName(link.get("name"))
        expected = SpatialInertia.SolidCylinderWithMass(
            body.default_mass(), dims["radius"], dims["length"], [0.0, 0.0, 1.0]
        ).Shift(-centre)  # about the body origin, where the joint is
        got = body.default_spatial_inertia()
        assert got.IsPhysicallyValid()
        np.testing.assert_allclose(got.CopyToFullMatrix6(), expected.CopyToFullMatrix6(), atol=1e-10)


def test_three_link_inertias_are_its_rods_and_tip_spheres():
    plant = make_model_plant("three_link.sdf")
    for link in ET.parse(model_path("three_link.sdf")).getroot().iter("link"):
        if link.get("name") == "base":
            continue
        parts = dict((shape, (dims, centre)) for shape, dims, centre in _visuals(link))
        m_rod, m_tip = THREE_LINK_PARTS[link.get("name")]
        rod, rod_at = parts["cylinder"]
        tip, tip_at = parts["sphere"]
        expected = SpatialInertia.SolidCylinderWithMass(m_rod, rod["radius"], rod["length"], [1.0, 0.0, 0.0]).Shift(-rod_at)
        expected += SpatialInertia.SolidSphereWithMass(m_tip, tip["radius"]).Shift(-tip_at)
        got = plant.GetBodyByName(link.get("name")).default_spatial_inertia()
        assert got.IsPhysicallyValid()
        np.testing.assert_allclose(got.CopyToFullMatrix6(), expected.CopyToFullMatrix6(), atol=1e-10)


def test_seven_link_is_a_cobot_sized_seven_joint_arm():
    plant = make_model_plant("seven_link.sdf")
    joints = [plant.get_joint(i) for i in plant.GetJointIndices() if isinstance(plant.get_joint(i), RevoluteJoint)]
    axes = [tuple(np.abs(j.revolute_axis()).round(6)) for j in joints]
    assert axes == [(0, 0, 1), (0, 1, 0)] * 3 + [(0, 0, 1)]  # alternating z / y
    assert 12.0 <= moving_mass(plant) <= 20.0
    ctx = plant.CreateDefaultContext()  # straight up: shoulder at 0.3 m, reach 0.88 m above it
    flange = plant.GetFrameByName("ee").CalcPoseInWorld(ctx).translation()
    assert flange[2] - 0.3 == pytest.approx(0.88)


def test_null_space_posture_torque_cannot_accelerate_the_task(rng):
    plant = make_model_plant("seven_link.sdf")
    s = load_scenario("seven_link.yaml")
    kin = TaskKinematics(plant, task_selection(s, plant))
    n = plant.num_velocities()
    to_torque = TaskForceToTorque(3, n, PostureGains(kp=20.0), np.asarray(s.arm.q0))
    ctx = to_torque.CreateDefaultContext()
    to_torque.GetInputPort("task_force").FixValue(ctx, np.zeros(3))
    plant_ctx = plant.CreateDefaultContext()
    for _ in range(10):
        q = np.asarray(s.arm.q0) + rng.uniform(-0.5, 0.5, n)
        ts = kin.evaluate(np.concatenate([q, rng.uniform(-1.0, 1.0, n)]))
        plant.SetPositions(plant_ctx, q)
        Minv = np.linalg.inv(plant.CalcMassMatrix(plant_ctx))  # from the plant, not the TaskState
        N_T = ts.null_projector
        assert np.max(np.abs(ts.J @ Minv @ N_T)) < 1e-9 * np.max(np.abs(ts.J @ Minv))
        to_torque.GetInputPort("task_state").FixValue(ctx, AbstractValue.Make(ts))
        tau = to_torque.GetOutputPort("generalized_force").Eval(ctx)  # u = 0: the posture term alone
        assert np.linalg.norm(tau) > 1.0
        assert np.linalg.norm(ts.J @ Minv @ tau) < 1e-9 * np.linalg.norm(Minv @ tau)


def test_mismatch_reaches_only_the_side_it_belongs_to():
    base = load_scenario("seven_link.yaml")

    def built(**mismatch):
        return build_diagram(dataclasses.replace(base, mismatch=dataclasses.replace(base.mismatch, **mismatch)), "ctc")

    def total_mass(plant):
        return plant.CalcTotalMass(plant.CreateDefaultContext())

    nominal = total_mass(make_model_plant("seven_link.sdf"))
    b = built(payload_kg=2.0)
    assert total_mass(b.plant) == pytest.approx(nominal + 2.0) and total_mass(b.model_plant) == pytest.approx(nominal)
    b = built(mass_error_percent=20.0)
    assert total_mass(b.plant) == pytest.approx(nominal) and total_mass(b.model_plant) == pytest.approx(1.2 * nominal)
    b = built(length_error_percent=10.0)
    q0 = np.asarray(base.arm.q0)
    true_p, model_p = (TaskKinematics(p, dataclasses.replace(b.task, origin=(0.0,) * 3)).position(q0)
                       for p in (b.plant, b.model_plant))
    np.testing.assert_allclose(model_p, 1.1 * true_p, rtol=1e-12)  # every length, joints to flange
    b = built(joint_friction=[0.3] * 7)

    def damping(plant):
        return [plant.get_joint(i).default_damping() for i in plant.GetJointIndices()
                if isinstance(plant.get_joint(i), RevoluteJoint)]

    assert damping(b.plant) == [0.3] * 7 and damping(b.model_plant) == [0.0] * 7


def test_ftismc_bsp_tracks_the_3d_path_while_the_human_pushes():
    s = scenario("seven_link", "{duration: 2.5, human: {t_on: 0.2, t_off: 10.0, ramp: 0.5}}")
    result = simulate(s, "ftismc_bsp")
    logs, summary = result.logs, result.summary
    after = logs["t"] >= 1.0
    assert np.all(np.linalg.norm(logs["f_e"][:, after], axis=0) == pytest.approx(12.0))  # pushing throughout
    assert np.all(np.ptp(logs["x_r"][:, after], axis=1) > 0.01)  # the reference moves along x, y and z
    err = np.linalg.norm(logs["x"] - logs["x_r"], axis=0)[after]
    assert err.max() < 1e-3
    assert summary["assumption1_holds"] and max(summary["max_abs_psi"]) < summary["rho"]


def test_posture_term_bounds_the_posture_and_leaves_the_task_alone():
    # Psi = 0 (no push, no disturbance, exact model): the task error of CTC then obeys
    # e'' + kd e' + kp e = 0 whatever the null space does, so the two runs must agree.
    common = ("{duration: 3.0, control: {mode: continuous}, disturbance: {enabled: false},"
              " human: {amplitudes: [0.0, 0.0, 0.0]}}")
    on = simulate(scenario("seven_link", common), "ctc").logs
    off = simulate(scenario("seven_link", common, "gains: {posture: {kp: 0.0, kd: 0.0, damping_ratio: 0.0}}"), "ctc").logs
    q0 = np.asarray(load_scenario("seven_link.yaml").arm.q0)[:, None]
    drift_on, drift_off = np.max(np.abs(on["q"] - q0)), np.max(np.abs(off["q"] - q0))
    assert drift_on < 0.4 and drift_off > 2.0 * drift_on
    assert np.max(np.abs(on["q"] - off["q"])) > 0.1  # the joints move differently ...
    e_on, e_off = on["x"] - on["x_r"], off["x"] - off["x_r"]
    assert np.max(np.abs(e_on)) > 1e-4
    assert np.max(np.abs(e_on - e_off)) < 1e-7  # ... the task does not


def test_payload_mismatch_is_rejected_by_the_ismc_layer_where_ctc_degrades():
    payload = 0.2 * moving_mass(make_model_plant("seven_link.sdf"))
    quiet = "{duration: 2.0, human: {amplitudes: [0.0, 0.0, 0.0]}}"
    loaded = f"mismatch: {{payload_kg: {payload!r}}}"
    ctc_exact = windowed_rmse(simulate(scenario("seven_link", quiet), "ctc").logs, 1.0)
    ctc = windowed_rmse(simulate(scenario("seven_link", quiet, loaded), "ctc").logs, 1.0)
    assert ctc > 2.0 * ctc_exact  # CTC alone degrades with the payload
    for name in ("ismc_ctc", "ftismc_bsp"):  # the layer over the same CTC, and the proposed one
        rmse = windowed_rmse(simulate(scenario("seven_link", quiet, loaded), name).logs, 1.0)
        assert rmse < 1e-4
        assert ctc / rmse > 100.0
