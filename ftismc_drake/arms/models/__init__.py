"""Arm model files shipped with the package, and the loader that applies model errors."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent


def model_path(name: str) -> Path:
    """A model shipped here by file name (e.g. "two_link.sdf"), or any existing path."""
    path = Path(name)
    if not path.is_absolute() and (MODELS_DIR / name).exists():
        path = MODELS_DIR / name
    if not path.exists():
        shipped = ", ".join(sorted(p.name for p in MODELS_DIR.glob("*.sdf")))
        raise FileNotFoundError(f"arm model {name!r} not found (shipped models: {shipped})")
    return path


def scaled_sdf(name: str, mass_scale: float = 1.0, length_scale: float = 1.0) -> str:
    """The SDFormat text of a model with every mass and every pose translation scaled.

    Used to build the controller's (wrong) model of the arm for model-mismatch studies: a
    length error moves joints, link frames and centres of mass together.
    """
    tree = ET.parse(model_path(name))
    for mass in tree.iter("mass"):
        mass.text = repr(float(mass.text) * mass_scale)
    for inertia in tree.iter("inertia"):
        for moment in inertia:
            moment.text = repr(float(moment.text) * mass_scale * length_scale**2)
    if length_scale != 1.0:
        for pose in tree.iter("pose"):
            values = [float(v) for v in (pose.text or "0 0 0 0 0 0").split()]
            values[:3] = [v * length_scale for v in values[:3]]
            pose.text = " ".join(repr(v) for v in values)
    return ET.tostring(tree.getroot(), encoding="unicode")
