"""The signed-power function [x]^a and the switching functions of the sliding-mode laws.

Every controller in the package takes these from here, so the convention for [x]^a (the paper's
notation, below eq 12: [x]^a = |x|^a sign(x), elementwise) is defined exactly once.

Each helper takes a numpy array (elementwise) or a Python float. The laws evaluate them axis by
axis on floats at every derivative evaluation, where the float branch costs a tenth of a numpy
call on a two-element array; post-processing and tests pass whole arrays.
"""

from __future__ import annotations

import math

import numpy as np

SWITCHING_KINDS = ("sign", "saturation", "super_twisting")


def sig(x: np.ndarray, a: float) -> np.ndarray:
    """[x]^a = |x|^a sign(x), elementwise (the paper's notation, eq 12)."""
    if isinstance(x, float):
        return math.copysign(abs(x) ** a, x) if x == x else x
    return np.sign(x) * np.abs(x) ** a


def sig_derivative(x: np.ndarray, a: float) -> np.ndarray:
    """d[x]^a/dx = a |x|^(a-1); infinite at x = 0 when a < 1 (the singularity of eq 13)."""
    if isinstance(x, float):
        if x == 0.0 and a < 1.0:
            return math.inf
        return a * abs(x) ** (a - 1.0)
    with np.errstate(divide="ignore"):
        return a * np.abs(x) ** (a - 1.0)


def _c1_band(a: float, delta: float) -> tuple[float, float]:
    """c1, c2 of the odd quadratic c1 x + c2 x|x| that meets [x]^a in value and slope at delta."""
    return (2.0 - a) * delta ** (a - 1.0), (a - 1.0) * delta ** (a - 2.0)


def sig_c1(x: np.ndarray, a: float, delta: float) -> np.ndarray:
    """[x]^a outside |x| <= delta, and inside it the odd quadratic c1 x + c2 x|x| that matches
    [x]^a in value and slope at |x| = delta, so the result is C1 with a bounded derivative.

    This is the nonsingular treatment of the backstepping stabilising function (erratum 7 in
    docs/assumptions.md): fixed-time outside the band, exponential inside it.
    """
    if isinstance(x, float):
        ax = abs(x)
        if ax > delta:  # outside the band (nearly always): no need for the band's constants
            return math.copysign(ax**a, x)
        c1, c2 = _c1_band(a, delta)
        return c1 * x + c2 * x * ax
    c1, c2 = _c1_band(a, delta)
    ax = np.abs(x)
    inner = c1 * x + c2 * x * ax
    return np.where(ax > delta, np.sign(x) * ax**a, inner)


def sig_c1_derivative(x: np.ndarray, a: float, delta: float) -> np.ndarray:
    """Derivative of sig_c1; bounded by (2 - a) delta^(a-1) for 0 < a < 1."""
    if isinstance(x, float):
        ax = abs(x)
        if ax > delta:
            return a * ax ** (a - 1.0)
        c1, c2 = _c1_band(a, delta)
        return c1 + 2.0 * c2 * ax
    c1, c2 = _c1_band(a, delta)
    ax = np.abs(x)
    with np.errstate(divide="ignore"):
        outer = a * np.where(ax > delta, ax, delta) ** (a - 1.0)
    return np.where(ax > delta, outer, c1 + 2.0 * c2 * ax)


def saturation(x: np.ndarray, phi: float) -> np.ndarray:
    """sat(x / phi): the boundary-layer replacement of sign(x), linear inside |x| < phi."""
    if isinstance(x, float):
        r = x / phi
        return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
    return np.clip(x / phi, -1.0, 1.0)


def sign(x: np.ndarray) -> np.ndarray:
    """sign(x), elementwise, with sign(0) = 0 and NaN kept (as numpy's)."""
    if isinstance(x, float):
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else x * 0.0)
    return np.sign(x)


def switch(x: np.ndarray, kind: str, phi: float) -> np.ndarray:
    """The discontinuous part of the reaching law: sign(x) (eq 17) or its boundary layer.

    The super-twisting option has its own state and is composed in the ISMC layer from
    `sig(x, 0.5)` and `sign`, so here it maps to sign for the integral channel.
    """
    if kind == "saturation":
        return saturation(x, phi)
    return sign(x)
