"""Sliding surfaces s(e, edot) for the integral sliding-mode layer, with their reaching laws.

Each surface gives s, the part of s_dot that the nominal closed loop would produce (the
integrand of eq 14 / eq 25 once the model's e_ddot = Xi u0 + Gamma - xddot_r is substituted),
the factor T1 that scales sigma_dot (1 except for the nonsingular surface, eq 27), and the
continuous reaching term that goes with it in eq 17: linear for the linear surface,
fixed-time for the two fixed-time surfaces.
"""


from dataclasses import dataclass

import numpy as np

from ftismc_drake.systems.switching import sig, sig_derivative
from ftismc_drake.util.validation import require_choice, require_greater, require_open_interval, require_positive

SURFACES = ("linear", "fixed_time", "nonsingular")


@dataclass
class SurfaceGains:
    """Gains of the three sliding surfaces (Section 4: k1 = 20, k2 = 50, m = 5/7, n = 5/3).

    c: slope of the linear surface s = edot + c e ("traditional ISMC"), 1/s.
    k1, k2, alpha, beta: eq 12, s = edot + k1 [e]^alpha + k2 [e]^beta; the paper sets
        alpha = m and beta = n.
    k5, k6, m, n: eq 23, s = e + k5^-kappa [edot + k6 [e]^n]^(1/m); the paper's parameter list
        suggests k5 = k1, k6 = k2.
    k5_exponent: kappa in eq 23: "inverse_m" (kappa = 1/m, erratum 6: makes s = 0 equal to
        edot = -k5 [e]^m - k6 [e]^n, the system eq 23_1 bounds) or "m" (as printed).
    singular_floor: |e| is floored at this value (m) where the fixed-time surface's
        |e|^(alpha-1) is evaluated, so the singular surface of eq 12-13 returns a large but
        finite number at e = 0 instead of inf.
    """

    c: float = 20.0
    k1: float = 20.0
    k2: float = 50.0
    alpha: float = 5.0 / 7.0
    beta: float = 5.0 / 3.0
    k5: float = 20.0
    k6: float = 50.0
    m: float = 5.0 / 7.0
    n: float = 5.0 / 3.0
    k5_exponent: str = "inverse_m"
    singular_floor: float = 1e-9

    def validate(self, prefix: str) -> None:
        for name in ("c", "k1", "k2", "k5", "k6", "singular_floor"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        require_open_interval(f"{prefix}.alpha", self.alpha, 0.0, 1.0)
        require_open_interval(f"{prefix}.m", self.m, 0.0, 1.0)
        require_greater(f"{prefix}.beta", self.beta, 1.0)
        require_greater(f"{prefix}.n", self.n, 1.0)
        require_choice(f"{prefix}.k5_exponent", self.k5_exponent, ("inverse_m", "m"))

    def fixed_time_bound(self) -> float:
        """T_s1 of eq 12_2 (equal to T_s2 of eq 23_1 when k5 = k1, k6 = k2, m = alpha, n = beta)."""
        return 1.0 / (self.k1 * (1.0 - self.alpha)) + 1.0 / (self.k2 * (self.beta - 1.0))

    def nonsingular_bound(self) -> float:
        """T_s2 of eq 23_1, seconds."""
        return 1.0 / (self.k5 * (1.0 - self.m)) + 1.0 / (self.k6 * (self.n - 1.0))


@dataclass
class ReachingGains:
    """The continuous part of the reaching law (Section 4: k3 = 20, k4 = 50, p = 5/7, q = 5/3).

    k3, k4, p, q: fixed-time reaching terms k3 [sigma]^p + k4 [sigma]^q of eq 17.
    linear_k: the linear reaching term k sigma of the traditional ISMC layer, 1/s.
    t1_floor: beyond the paper, used only by the `ftismc_t1` layer (reaching term divided by
        max(T1, t1_floor), see `ismc.IntegralSlidingModeLayer`); dimensionless.
    """

    k3: float = 20.0
    k4: float = 50.0
    p: float = 5.0 / 7.0
    q: float = 5.0 / 3.0
    linear_k: float = 20.0
    t1_floor: float = 1e-3

    def validate(self, prefix: str) -> None:
        require_positive(f"{prefix}.k3", self.k3)
        require_positive(f"{prefix}.k4", self.k4)
        require_positive(f"{prefix}.linear_k", self.linear_k)
        require_positive(f"{prefix}.t1_floor", self.t1_floor)
        require_open_interval(f"{prefix}.p", self.p, 0.0, 1.0)
        require_greater(f"{prefix}.q", self.q, 1.0)

    def reaching_bound(self, task_dim: int) -> float:
        """T_r of eq 22 / eq 28_5, seconds, for N = task_dim."""
        p, q, N = self.p, self.q, task_dim
        return 1.0 / (2 ** ((p + 1) / 2) * self.k3 * (1 - (p + 1) / 2)) + 1.0 / (
            2 ** ((q + 1) / 2) * self.k4 * N ** ((1 - q) / 2) * ((q + 1) / 2 - 1)
        )



def _at_least(x, floor: float):
    return max(x, floor) if isinstance(x, float) else np.maximum(x, floor)


class Surface:
    """Interface: value(e, edot), nominal_rate(e, edot, eddot_nom), gain(e, edot), each
    elementwise over the task axes, on floats (the layer's per-axis hot path) or arrays, and
    reach(sigma, gains), the continuous reaching term of eq 17 on one axis."""

    def value(self, e: np.ndarray, edot: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def nominal_rate(self, e: np.ndarray, edot: np.ndarray, eddot: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def gain(self, e: np.ndarray, edot: np.ndarray) -> np.ndarray:
        return 1.0 if isinstance(e, float) else np.ones_like(e)

    def reach(self, sigma: float, r: ReachingGains) -> float:
        # eq 17: k3 [sigma]^p + k4 [sigma]^q, the fixed-time reaching of both fixed-time surfaces.
        return r.k3 * sig(sigma, r.p) + r.k4 * sig(sigma, r.q)


class LinearSurface(Surface):
    """s = edot + c e, the traditional ISMC surface."""

    def __init__(self, g: SurfaceGains):
        self.c = g.c

    def value(self, e, edot):
        return edot + self.c * e

    def nominal_rate(self, e, edot, eddot):
        return eddot + self.c * edot

    def reach(self, sigma, r):
        # The traditional ISMC layer reaches with a linear term k sigma instead of eq 17's.
        return r.linear_k * sigma


class FixedTimeSurface(Surface):
    """s = edot + k1 [e]^alpha + k2 [e]^beta (eq 12); its rate (eq 13) is singular at e = 0."""

    def __init__(self, g: SurfaceGains):
        self.g = g

    def value(self, e, edot):
        g = self.g
        return edot + g.k1 * sig(e, g.alpha) + g.k2 * sig(e, g.beta)

    def nominal_rate(self, e, edot, eddot):
        g = self.g
        floored = _at_least(abs(e), g.singular_floor)
        return eddot + (g.k1 * sig_derivative(floored, g.alpha) + g.k2 * sig_derivative(e, g.beta)) * edot


class NonsingularSurface(Surface):
    """s = e + k5^-kappa [edot + k6 [e]^n]^(1/m) (eq 23, erratum 6 for kappa)."""

    def __init__(self, g: SurfaceGains):
        self.g = g
        kappa = 1.0 / g.m if g.k5_exponent == "inverse_m" else g.m
        self._scale = g.k5 ** (-kappa)

    def _inner(self, e, edot):
        return edot + self.g.k6 * sig(e, self.g.n)

    def value(self, e, edot):
        return e + self._scale * sig(self._inner(e, edot), 1.0 / self.g.m)

    def gain(self, e, edot):
        # T1 of eq 26; 1/m - 1 > 0, so it is finite everywhere and zero where edot = -k6 [e]^n.
        m = self.g.m
        return (self._scale / m) * abs(self._inner(e, edot)) ** (1.0 / m - 1.0)

    def nominal_rate(self, e, edot, eddot):
        g = self.g
        T2 = g.k6 * g.n * abs(e) ** (g.n - 1.0) * edot  # eq 26
        return edot + self.gain(e, edot) * (eddot + T2)  # integrand of eq 25, parenthesis as eq 24


SURFACE_CLASSES = {"linear": LinearSurface, "fixed_time": FixedTimeSurface, "nonsingular": NonsingularSurface}


def make_surface(kind: str, gains: SurfaceGains) -> Surface:
    """The surface of a kind in SURFACES, with its gains."""
    if kind not in SURFACE_CLASSES:
        raise ValueError(f"surface kind: must be one of {', '.join(SURFACES)}, got {kind!r}")
    return SURFACE_CLASSES[kind](gains)
