"""A wrist force/torque sensor: sampled, noisy, biased and low-pass filtered."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain, LinearSystem, RandomSource


def low_pass_pole(cutoff_hz: float, period: float) -> float:
    """Pole a of the first-order digital low-pass y[k+1] = a y[k] + (1 - a) u[k] whose
    continuous prototype has corner frequency cutoff_hz (a = exp(-2 pi f_c h))."""
    return math.exp(-2.0 * math.pi * cutoff_hz * period)


class ForceTorqueSensor(Diagram):
    """y[k+1] = a y[k] + (1 - a) (f(t_k) + b + sigma w_k), y held between samples.

    f the true force, b a constant bias, w_k unit white Gaussian noise from Drake's
    `RandomSource` (seeded by `seed_noise`), a = exp(-2 pi f_c h), h = 1 / rate_hz.

    Input  `true_force`: f (d), N.
    Output `measured_force`: y (d), N; a discrete state, zero until the first sample.
    """

    def __init__(self, rate_hz: float, noise_std, bias, cutoff_hz: float, seed: int):
        super().__init__()
        self.noise_std = np.asarray(noise_std, dtype=float)
        self.bias = np.asarray(bias, dtype=float)
        d = self.noise_std.size
        if self.bias.shape != (d,):
            raise ValueError(f"bias needs {d} entries, got {self.bias.shape}")
        if not rate_hz > 0 or not 0 < cutoff_hz < rate_hz / 2:
            raise ValueError(f"need rate_hz > 0 and 0 < cutoff_hz < rate_hz / 2, got {rate_hz}, {cutoff_hz}")
        if np.any(self.noise_std < 0):
            raise ValueError(f"noise_std must be >= 0, got {self.noise_std}")
        self.period = 1.0 / float(rate_hz)
        self.seed = int(seed)
        a = low_pass_pole(cutoff_hz, self.period)
        builder = DiagramBuilder()
        self._noise = builder.AddNamedSystem(
            "noise", RandomSource(RandomDistribution.kGaussian, d, self.period)
        )
        scale = builder.AddNamedSystem("noise_std", Gain(self.noise_std))
        offset = builder.AddNamedSystem("bias", ConstantVectorSource(self.bias))
        total = builder.AddNamedSystem("f_plus_bias_plus_noise", Adder(3, d))
        I = np.eye(d)
        lowpass = builder.AddNamedSystem(
            "low_pass", LinearSystem(a * I, (1.0 - a) * I, I, np.zeros((d, d)), self.period)
        )
        builder.Connect(self._noise.get_output_port(), scale.get_input_port())
        builder.Connect(scale.get_output_port(), total.get_input_port(1))
        builder.Connect(offset.get_output_port(), total.get_input_port(2))
        builder.Connect(total.get_output_port(), lowpass.get_input_port())
        builder.ExportInput(total.get_input_port(0), "true_force")
        builder.ExportOutput(lowpass.get_output_port(), "measured_force")
        builder.BuildInto(self)

    def seed_noise(self, root_context: Context) -> None:
        """Seeds the noise in a root context that contains this sensor: the same seed gives
        the same noise in every run (Drake's default seed differs per RandomSource built)."""
        context = self._noise.GetMyMutableContextFromRoot(root_context)
        self._noise.SetRandomContext(context, RandomGenerator(self.seed))
