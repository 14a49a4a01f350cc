"""Arm model files: the ones shipped here, files by path, and models of the example-robot-data
package (named "example-robot-data:<path under its robots/ folder>"); and the SDF rewriter that
applies model errors."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent

# A model of the example-robot-data package (PyPI, installed by cmeel under
# site-packages/cmeel.prefix/share/example-robot-data), e.g.
# "example-robot-data:panda_description/urdf/panda.urdf".
ROBOT_DATA = "example-robot-data"
_ROBOT_DATA_SHARE = "cmeel.prefix/share/example-robot-data"


def robot_data_root() -> Path:
    """The folder of the installed example-robot-data package (its robots/ and package.xml).

    Located through the distribution's own file list (importlib.metadata), which works whether or
    not cmeel has put its prefix on sys.path.
    """
    try:
        dist = metadata.distribution(ROBOT_DATA)
    except metadata.PackageNotFoundError:
        raise FileNotFoundError(f"{ROBOT_DATA} is not installed (pip install {ROBOT_DATA})") from None
    root = Path(dist.locate_file(_ROBOT_DATA_SHARE))
    if not (root / "robots").is_dir():
        raise FileNotFoundError(f"{ROBOT_DATA} {dist.version} has no {_ROBOT_DATA_SHARE}/robots folder")
    return root


def model_path(name: str) -> Path:
    """A model shipped here by file name (e.g. "two_link.sdf"), one of example-robot-data as
    "example-robot-data:<path under robots/>", or any existing path."""
    prefix = ROBOT_DATA + ":"
    if name.startswith(prefix):
        path = robot_data_root() / "robots" / name[len(prefix):]
        if not path.is_file():
            raise FileNotFoundError(f"arm model {name!r} not found: no file {path}")
        return path
    path = Path(name)
    if not path.is_absolute() and (MODELS_DIR / name).exists():
        path = MODELS_DIR / name
    if not path.exists():
        shipped = ", ".join(sorted(p.name for p in MODELS_DIR.glob("*.sdf")))
        raise FileNotFoundError(
            f"arm model {name!r} not found (shipped models: {shipped}; or {prefix}<path under robots/>)"
        )
    return path


def scaled_sdf(name: str, mass_scale: float = 1.0, length_scale: float = 1.0) -> str:
    """The SDFormat text of a model with every mass and every pose translation scaled.

    Used to build the controller's (wrong) model of the arm for model-mismatch studies: a
    length error moves joints, link frames and centres of mass together. (URDF models:
    `arms.urdf.prepare_urdf`.)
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
