"""Building the simulated arm and the controller's model of it, from a model name and its
parameters (mass and length scales, payload, joint friction)."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint, RotationalInertia, SpatialInertia

from ftismc_drake.arms.models import model_path, scaled_sdf


def add_arm(
    plant: MultibodyPlant,
    model: str,
    *,
    mass_scale: float = 1.0,
    length_scale: float = 1.0,
) -> None:
    """Parses the arm into `plant` (not finalised), optionally with scaled masses and lengths."""
    parser = Parser(plant)
    if mass_scale == 1.0 and length_scale == 1.0:
        parser.AddModels(str(model_path(model)))
    else:
        parser.AddModelsFromString(scaled_sdf(model, mass_scale, length_scale), "sdf")


def add_payload(plant: MultibodyPlant, frame: str, mass: float, point) -> None:
    """Welds a point mass `mass` (kg) at `point` (m, in `frame`) onto the arm (not finalised)."""
    F = plant.GetFrameByName(frame)
    inertia = SpatialInertia.MakeFromCentralInertia(mass, np.zeros(3), RotationalInertia(0.0, 0.0, 0.0))
    body = plant.AddRigidBody("payload", F.body().model_instance(), inertia)
    plant.WeldFrames(F, body.body_frame(), RigidTransform(np.asarray(point, dtype=float)))


def set_joint_damping(plant: MultibodyPlant, damping) -> None:
    """Viscous friction (N m s/rad) on each revolute joint, in joint order (not finalised)."""
    joints = [
        plant.get_joint(i) for i in plant.GetJointIndices() if isinstance(plant.get_joint(i), RevoluteJoint)
    ]
    if len(damping) != len(joints):
        raise ValueError(f"set_joint_damping: damping must have {len(joints)} entries (one per revolute joint), "
                         f"got {len(damping)}")
    for joint, value in zip(joints, damping):
        joint.set_default_damping(float(value))


def make_model_plant(model: str, *, mass_scale: float = 1.0, length_scale: float = 1.0) -> MultibodyPlant:
    """A finalised continuous plant used only as the controller's model of the arm."""
    plant = MultibodyPlant(0.0)
    add_arm(plant, model, mass_scale=mass_scale, length_scale=length_scale)
    plant.Finalize()
    return plant


def moving_mass(plant: MultibodyPlant) -> float:
    """Mass of the bodies some joint moves (the arm without its fixed base), kg; finalised plant.

    The reference a payload is given against in the mismatch study ("% of the arm's mass").
    """
    joints = [i for i in plant.GetJointIndices() if plant.get_joint(i).num_velocities() > 0]
    bodies = plant.GetBodiesKinematicallyAffectedBy(joints) if joints else []
    return float(sum(plant.get_body(b).default_mass() for b in bodies))
