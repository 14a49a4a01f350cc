"""The logged signals of one run, and their file (log.npz)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Iterator

import numpy as np

from ftismc_drake.runs.io import write_npz


@dataclass(eq=False)
class RunLog(Mapping):
    """One run's signals at the log period: `t` is (samples,), every other signal (dim x samples).

    t: sample times, s.
    q, v, vdot: joint positions (rad), rates (rad/s) and accelerations (rad/s^2) of the
        simulated arm (vdot from its own forward dynamics).
    x: task position of the simulated arm, m.
    x_r, xdot_r, xddot_r: the reference the controller tracks (the admittance output), m, m/s,
        m/s^2.
    x_d: the desired path, m.
    f_e: the human force on the task axes, N.
    u: the controller's task force, N.
    tau: the joint torque applied to the arm, N m.
    sigma: the integral sliding variable, in the units of the layer's surface (sliding-mode
        controllers only).
    u0: the nominal controller's task force inside a sliding-mode layer, N.
    tau_cmd: the commanded joint torque before the actuators clip it, N m (with a torque limit).
    extra: further named signals, (dim x samples) each.

    Read like the dict it replaces: `log["x"]`, `"sigma" in log`, `list(log)` (the names that
    are present), `log["new_signal"] = array`.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    vdot: np.ndarray
    x: np.ndarray
    x_r: np.ndarray
    xdot_r: np.ndarray
    xddot_r: np.ndarray
    x_d: np.ndarray
    f_e: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    sigma: np.ndarray | None = None
    u0: np.ndarray | None = None
    tau_cmd: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def from_signals(cls, signals: Mapping[str, np.ndarray], source: str = "the log") -> RunLog:
        """A log from named arrays; names other than the fields go to `extra`."""
        missing = [n for n in REQUIRED if n not in signals]
        if missing:
            raise ValueError(f"{source} lacks the signals {', '.join(missing)}")
        named = {n: signals[n] for n in _NAMES if n in signals}
        return cls(**named, extra={k: v for k, v in signals.items() if k not in _NAMES})

    def __getitem__(self, name: str) -> np.ndarray:
        value = getattr(self, name, None) if name in _NAMES else self.extra.get(name)
        if value is None:
            raise KeyError(name)
        return value

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        if name in _NAMES:
            setattr(self, name, value)
        else:
            self.extra[name] = value

    def __iter__(self) -> Iterator[str]:
        yield from (n for n in _NAMES if getattr(self, n) is not None)
        yield from self.extra

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def as_dict(self) -> dict[str, np.ndarray]:
        return dict(self.items())

    def first(self, samples: int) -> RunLog:
        """The log of the first `samples` samples (signals not sampled in time are kept whole)."""
        return RunLog.from_signals({k: v[..., :samples] if v.shape[-1:] == self.t.shape else v
                                    for k, v in self.items()})

    def save(self, path: str | Path) -> Path:
        """Writes the signals as a compressed .npz, atomically."""
        return write_npz(path, self.as_dict())

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Reads a log.npz written by `save`; a folder means its log.npz."""
        path = Path(path) / "log.npz" if Path(path).is_dir() else Path(path)
        with np.load(path) as data:
            return cls.from_signals({key: data[key] for key in data.files}, source=str(path))


_NAMES = tuple(f.name for f in fields(RunLog) if f.name != "extra")
REQUIRED = tuple(f.name for f in fields(RunLog) if f.default is MISSING and f.default_factory is MISSING)
