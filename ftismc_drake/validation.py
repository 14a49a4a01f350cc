"""Parameter checks that name the offending field and the range its equation needs."""

from __future__ import annotations

import math
from typing import Iterable


class ConfigError(ValueError):
    """A scenario or gain value is outside the range the method needs.

    `field` is the dotted path of the value in the scenario (e.g. "gains.bsp.alpha").
    """

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def _values(value) -> list[float]:
    return list(value) if isinstance(value, Iterable) and not isinstance(value, str) else [value]


def require_finite(field: str, value) -> None:
    for v in _values(value):
        if not math.isfinite(float(v)):
            raise ConfigError(field, f"must be finite, got {v}")


def require_positive(field: str, value) -> None:
    """Every entry of value must be > 0."""
    require_finite(field, value)
    for v in _values(value):
        if not float(v) > 0.0:
            raise ConfigError(field, f"must be > 0, got {v}")


def require_nonnegative(field: str, value) -> None:
    require_finite(field, value)
    for v in _values(value):
        if not float(v) >= 0.0:
            raise ConfigError(field, f"must be >= 0, got {v}")


def require_open_interval(field: str, value: float, lo: float, hi: float) -> None:
    """lo < value < hi, e.g. the fractional exponents 0 < alpha < 1."""
    require_finite(field, value)
    if not lo < float(value) < hi:
        raise ConfigError(field, f"must satisfy {lo:g} < {field.rsplit('.', 1)[-1]} < {hi:g}, got {value}")


def require_greater(field: str, value: float, lo: float) -> None:
    """value > lo, e.g. the exponents beta > 1."""
    require_finite(field, value)
    if not float(value) > lo:
        raise ConfigError(field, f"must be > {lo:g}, got {value}")


def require_choice(field: str, value: str, choices: Iterable[str]) -> None:
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(field, f"must be one of {', '.join(choices)}; got {value!r}")


def require_length(field: str, value, length: int) -> None:
    if len(value) != length:
        raise ConfigError(field, f"must have {length} entries, got {len(value)}")
