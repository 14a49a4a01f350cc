"""Online instability detection from the spectrum of the measured interaction force.

Dimeas and Aspragathos 2016 ("Online stability in human-robot cooperation with admittance
control", IEEE Trans. Haptics 9(2)): a person cannot move intentionally faster than a crossover
frequency (about 20 Hz), so force content above it is the coupled loop oscillating. Over the last
N samples of each force axis,

    I_w    = sum_{f_j > f_c} |F_j| / sum_{j >= 1} |F_j|      (j over the positive-frequency bins)
    I_frms = RMS(last p samples) / f_max
    I_s   <- I_w I_frms + lambda I_s                          (a leaky sum: at rest I_s = 0)

as fzi-forschungszentrum-informatik/cartesian_controllers' stability_observer.py computes it
(N = 128, f_c = 20 Hz, lambda = 0.99, f_max = 100 N, p = 25). That script takes the 2-D FFT over
samples and axes and reads one axis; here each axis has its own 1-D spectrum and the index is
the largest over the axes (docs/assumptions.md).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from ftismc_drake.util.validation import ConfigError, require_open_interval, require_positive


@dataclass
class InstabilityIndexParams:
    """The frequency-domain instability index (docs/stability.md).

    samples: N, samples in the spectrum's window (a power of two is fastest; >= 8).
    crossover_hz: f_c, Hz: force content above it counts as oscillation (below Nyquist).
    forgetting: lambda of the leaky sum, 0 < lambda < 1.
    force_scale: f_max, N: the RMS force that counts fully.
    rms_samples: p, samples of the RMS window (<= samples).
    taper: multiply the window by a Hann taper before the FFT (false: the rectangular window of
        the fzi script). Without it a slowly varying force leaks into every bin (a ramp's edge
        in the window has a 1/f spectrum), so the index grows with the force itself: measured
        7.3 on a settled run (docs/stability.md).
    """

    samples: int = 128
    crossover_hz: float = 20.0
    forgetting: float = 0.99
    force_scale: float = 100.0
    rms_samples: int = 25
    taper: bool = True

    def validate(self, prefix: str, rate_hz: float | None = None) -> None:
        if self.samples < 8:
            raise ConfigError(f"{prefix}.samples", f"must be >= 8, got {self.samples}")
        require_positive(f"{prefix}.crossover_hz", self.crossover_hz)
        if rate_hz is not None and not self.crossover_hz < rate_hz / 2:
            raise ConfigError(f"{prefix}.crossover_hz", f"must be below the Nyquist rate {rate_hz / 2} Hz, got {self.crossover_hz}")
        require_open_interval(f"{prefix}.forgetting", self.forgetting, 0.0, 1.0)
        require_positive(f"{prefix}.force_scale", self.force_scale)
        if not 1 <= self.rms_samples <= self.samples:
            raise ConfigError(f"{prefix}.rms_samples", f"must be 1..samples = {self.samples}, got {self.rms_samples}")


def spectral_fraction(window: np.ndarray, period: float, crossover_hz: float, taper: bool = False) -> np.ndarray:
    """I_w per axis of `window` (N x d, oldest first): the share of the amplitude spectrum's
    positive-frequency bins (DC and, for even N, Nyquist left out) above crossover_hz; with
    `taper`, of the spectrum of the window times a Hann taper."""
    n = window.shape[0]
    if taper:
        window = window * np.hanning(n)[:, None]
    amplitude = np.abs(np.fft.fft(window, axis=0))[1: (n + 1) // 2]  # an odd N has no Nyquist bin to drop
    freq = np.fft.fftfreq(n, d=period)[1: (n + 1) // 2]
    total = amplitude.sum(axis=0)
    high = amplitude[freq > crossover_hz].sum(axis=0)
    return np.divide(high, total, out=np.zeros_like(total), where=total > 0)


class InstabilityIndex(LeafSystem):
    """I_s of the force read every `period` s.

    Input  `force` (d), N.
    Output `index` (1): max over the axes of I_s (dimensionless), held between samples.
    Discrete state: the last N samples of each axis (zero before the first), then I_s per axis.
    """

    def __init__(self, d: int, period: float, params: InstabilityIndexParams):
        super().__init__()
        if not period > 0:
            raise ValueError(f"InstabilityIndex.period: must be > 0 s, got {period}")
        params.validate("InstabilityIndex", 1.0 / period)
        self.period, self.params, self._d = float(period), params, d
        n = params.samples
        self._force = self.DeclareVectorInputPort("force", d)
        self._state = self.DeclareDiscreteState(n * d + d)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "index", 1, lambda c, o: o.SetAtIndex(0, float(np.max(c.get_discrete_state(self._state).value()[n * d:]))),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})

    def step(self, window: np.ndarray, index: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(window, I_s) after one sample `force` (d) enters `window` (N x d, oldest first)."""
        p = self.params
        window = np.vstack([window[1:], force])
        rms = np.sqrt(np.mean(window[-p.rms_samples:] ** 2, axis=0)) / p.force_scale
        return window, spectral_fraction(window, self.period, p.crossover_hz, p.taper) * rms + p.forgetting * index

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        n, d = self.params.samples, self._d
        x = context.get_discrete_state(self._state).value()
        window, index = self.step(x[: n * d].reshape(n, d), x[n * d:], self._force.Eval(context))
        discrete_state.set_value(self._state, np.concatenate([window.ravel(), index]))
